//! Parsing whatever an MLLM answered into start, end and box.
//!
//! Models rarely answer exactly the JSON they were asked for. In order, this tries:
//! 1. JSON in a Markdown code fence (```` ```json … ``` ````), then every balanced `{…}` / `[…]`
//!    in the text (JSON inside prose), each also after light repairs (single quotes, trailing
//!    commas, `//` comments stripped);
//! 2. in a JSON value, the arrow under any of the usual key names (`start`/`start_point`/`from`/
//!    `origin`/`tail`…, `end`/`end_point`/`to`/`target`/`head`…), an arrow given as two points or four
//!    numbers (`arrow`, `points`, `line`), objects nested under `arrow`, `visual_prompt`, `answer`,
//!    `result`…, lists of detections (Qwen2.5-VL's `[{"bbox_2d": …, "label": …}]`); points as
//!    `[x, y]`, `{"x", "y"}`, `"(x, y)"` or strings of numbers; boxes as four numbers, two corners,
//!    `{x_min, y_min, x_max, y_max}` (and `xmin`, `left/top/right/bottom`, `x/y/width/height`);
//!    Gemini's `box_2d` and `point`, which are `[y, x]`-ordered, are reordered to `[x, y]`;
//! 3. without JSON: Qwen2-VL's `<|box_start|>(x1,y1),(x2,y2)<|box_end|>`, Molmo's
//!    `<point x=".." y="..">` tags, and finally the first two `(x, y)` pairs of the prose as start
//!    and end.
//!
//! Coordinates come out in the model's own convention; [`super::coords`] converts them to pixels.
//! An explicit `null` start or end is kept as "no arrow" (the model said it cannot see the object).

use serde_json::Value;

/// An answer's arrow and box in the model's coordinates, `[x, y]` order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParsedAnswer {
    pub start: Option<[f64; 2]>,
    pub end: Option<[f64; 2]>,
    /// `[x_min, y_min, x_max, y_max]`.
    pub bbox: Option<[f64; 4]>,
}

impl ParsedAnswer {
    /// Both arrow endpoints present.
    pub fn has_arrow(&self) -> bool {
        self.start.is_some() && self.end.is_some()
    }
}

const START_KEYS: &[&str] = &[
    "start",
    "start_point",
    "startpoint",
    "start_xy",
    "start_2d",
    "arrow_start",
    "from",
    "origin",
    "source",
    "begin",
    "tail",
    "p1",
    "pick",
    "object_center",
    "start_position",
];
const END_KEYS: &[&str] = &[
    "end",
    "end_point",
    "endpoint",
    "end_xy",
    "end_2d",
    "arrow_end",
    "to",
    "target",
    "destination",
    "goal",
    "head",
    "tip",
    "p2",
    "place",
    "target_point",
    "goal_point",
    "end_position",
];
/// Keys of `[x_min, y_min, x_max, y_max]` boxes.
const BBOX_KEYS: &[&str] = &[
    "bbox",
    "box",
    "bbox_2d",
    "bounding_box",
    "boundingbox",
    "target_bbox",
    "object_bbox",
    "object_box",
    "rect",
    "bbox_xyxy",
];
/// Keys of Gemini's `[y_min, x_min, y_max, x_max]` boxes.
const BBOX_YX_KEYS: &[&str] = &["box_2d"];
/// Keys holding a whole arrow (two points or four numbers).
const ARROW_KEYS: &[&str] = &["arrow", "points", "line", "arrow_points", "trajectory"];
/// Keys an answer is commonly nested under.
const NEST_KEYS: &[&str] = &[
    "arrow",
    "visual_prompt",
    "answer",
    "result",
    "output",
    "response",
    "prediction",
    "data",
];

/// Parses an answer; `None` when nothing resembling an arrow or a box is in it.
pub fn parse_answer(text: &str) -> Option<ParsedAnswer> {
    let text = text.trim();
    if text.is_empty() {
        return None;
    }
    for candidate in json_candidates(text) {
        for repaired in repairs(&candidate) {
            if let Ok(v) = serde_json::from_str::<Value>(&repaired) {
                if let Some(a) = from_value(&v) {
                    return Some(a);
                }
            }
        }
    }
    from_tokens(text).or_else(|| from_pairs(text))
}

/// Fenced blocks first, then every balanced bracket span, outermost first.
fn json_candidates(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("```") {
        let after = &rest[i + 3..];
        let body_start = after.find('\n').map_or(0, |n| n + 1);
        let Some(close) = after[body_start..].find("```") else {
            out.push(after[body_start..].to_string());
            break;
        };
        out.push(after[body_start..body_start + close].to_string());
        rest = &after[body_start + close + 3..];
    }
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'{' || bytes[i] == b'[' {
            if let Some(end) = matching_close(bytes, i) {
                out.push(text[i..=end].to_string());
                // Inner spans of a span that fails are tried too: continue inside.
            }
        }
        i += 1;
    }
    out
}

/// Index of the bracket closing the one at `open`, skipping strings.
fn matching_close(bytes: &[u8], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    let mut in_str: Option<u8> = None;
    let mut escaped = false;
    for (k, &c) in bytes.iter().enumerate().skip(open) {
        if let Some(q) = in_str {
            if escaped {
                escaped = false;
            } else if c == b'\\' {
                escaped = true;
            } else if c == q {
                in_str = None;
            }
            continue;
        }
        match c {
            b'"' => in_str = Some(c),
            b'{' | b'[' => depth += 1,
            b'}' | b']' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(k);
                }
            }
            _ => {}
        }
    }
    None
}

/// The text as is, then with single quotes, trailing commas and `//` comments repaired.
fn repairs(s: &str) -> Vec<String> {
    let mut fixed: String = s
        .lines()
        .map(|l| match l.find("//") {
            // Keep `//` inside strings such as URLs: only strip when no quote follows.
            Some(i) if !l[i..].contains('"') => &l[..i],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    if !fixed.contains('"') {
        fixed = fixed.replace('\'', "\"");
    }
    let mut no_trailing = String::with_capacity(fixed.len());
    let chars: Vec<char> = fixed.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        if c == ',' {
            let next = chars[i + 1..].iter().find(|c| !c.is_whitespace());
            if matches!(next, Some('}') | Some(']')) {
                continue;
            }
        }
        no_trailing.push(c);
    }
    let mut out = vec![s.to_string()];
    if no_trailing != s {
        out.push(no_trailing);
    }
    out
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().trim_end_matches("px").trim().parse().ok(),
        _ => None,
    }
}

fn numbers(v: &Value) -> Option<Vec<f64>> {
    match v {
        Value::Array(a) => {
            // Flatten one level: [[x, y], [x, y]] → [x, y, x, y].
            let mut out = Vec::new();
            for e in a {
                match e {
                    Value::Array(inner) => {
                        for x in inner {
                            out.push(number(x)?);
                        }
                    }
                    Value::Object(_) => out.extend(point(e)?),
                    other => out.push(number(other)?),
                }
            }
            Some(out)
        }
        Value::String(s) => {
            let nums = numbers_in(s);
            (!nums.is_empty()).then_some(nums)
        }
        _ => None,
    }
}

/// Every number in a string, in order.
fn numbers_in(s: &str) -> Vec<f64> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let flush = |cur: &mut String, out: &mut Vec<f64>| {
        if let Ok(v) = cur.parse::<f64>() {
            out.push(v);
        }
        cur.clear();
    };
    for c in s.chars() {
        if c.is_ascii_digit() || c == '.' || (c == '-' && cur.is_empty()) {
            cur.push(c);
        } else {
            flush(&mut cur, &mut out);
        }
    }
    flush(&mut cur, &mut out);
    out
}

/// A key's value looked up case-insensitively, ignoring `-` and spaces.
fn get<'a>(obj: &'a serde_json::Map<String, Value>, keys: &[&str]) -> Option<&'a Value> {
    let norm = |k: &str| k.to_ascii_lowercase().replace(['-', ' '], "_");
    for want in keys {
        for (k, v) in obj {
            let k = norm(k);
            if k == *want || k.replace('_', "") == want.replace('_', "") {
                return Some(v);
            }
        }
    }
    None
}

/// A point: `[x, y]`, `{"x", "y"}`, `"(x, y)"`.
fn point(v: &Value) -> Option<[f64; 2]> {
    match v {
        Value::Object(o) => {
            if let (Some(x), Some(y)) = (get(o, &["x"]), get(o, &["y"])) {
                return Some([number(x)?, number(y)?]);
            }
            if let Some(p) = get(o, &["point", "point_2d", "xy", "coordinates"]) {
                return point(p);
            }
            None
        }
        other => {
            let n = numbers(other)?;
            (n.len() == 2).then(|| [n[0], n[1]])
        }
    }
}

/// A box: four numbers (or two corners), or an object of named sides.
fn bbox(v: &Value) -> Option<[f64; 4]> {
    if let Value::Object(o) = v {
        let side = |keys: &[&str]| get(o, keys).and_then(number);
        if let (Some(x0), Some(y0), Some(x1), Some(y1)) = (
            side(&["x_min", "xmin", "left", "x1"]),
            side(&["y_min", "ymin", "top", "y1"]),
            side(&["x_max", "xmax", "right", "x2"]),
            side(&["y_max", "ymax", "bottom", "y2"]),
        ) {
            return Some(ordered([x0, y0, x1, y1]));
        }
        if let (Some(x), Some(y), Some(w), Some(h)) = (
            side(&["x"]),
            side(&["y"]),
            side(&["width", "w"]),
            side(&["height", "h"]),
        ) {
            return Some(ordered([x, y, x + w, y + h]));
        }
        return get(o, BBOX_KEYS).and_then(bbox);
    }
    let n = numbers(v)?;
    (n.len() == 4).then(|| ordered([n[0], n[1], n[2], n[3]]))
}

fn ordered(b: [f64; 4]) -> [f64; 4] {
    [
        b[0].min(b[2]),
        b[1].min(b[3]),
        b[0].max(b[2]),
        b[1].max(b[3]),
    ]
}

fn swap_yx_box(b: [f64; 4]) -> [f64; 4] {
    ordered([b[1], b[0], b[3], b[2]])
}

/// An arrow given whole: two points, or four numbers `[x1, y1, x2, y2]`.
fn arrow(v: &Value) -> Option<([f64; 2], [f64; 2])> {
    if let Value::Object(o) = v {
        let s = get(o, START_KEYS).and_then(point)?;
        let e = get(o, END_KEYS).and_then(point)?;
        return Some((s, e));
    }
    let n = numbers(v)?;
    (n.len() == 4).then(|| ([n[0], n[1]], [n[2], n[3]]))
}

fn is_null(obj: &serde_json::Map<String, Value>, keys: &[&str]) -> bool {
    matches!(get(obj, keys), Some(Value::Null))
}

fn from_value(v: &Value) -> Option<ParsedAnswer> {
    match v {
        Value::Array(items) => {
            // A list of detections or answers: the first that yields something.
            if let Some(a) = items.iter().filter(|i| i.is_object()).find_map(from_value) {
                return Some(a);
            }
            // A bare arrow `[[x1, y1], [x2, y2]]` or `[x1, y1, x2, y2]` is ambiguous with a box; a
            // list of exactly two points is read as an arrow.
            if items.len() == 2 && items.iter().all(|i| point(i).is_some()) {
                let (s, e) = arrow(v)?;
                return Some(ParsedAnswer {
                    start: Some(s),
                    end: Some(e),
                    bbox: None,
                });
            }
            None
        }
        Value::Object(o) => {
            let mut a = ParsedAnswer {
                start: get(o, START_KEYS).and_then(point),
                end: get(o, END_KEYS).and_then(point),
                bbox: get(o, BBOX_KEYS).and_then(bbox),
            };
            if a.bbox.is_none() {
                a.bbox = get(o, BBOX_YX_KEYS).and_then(bbox).map(swap_yx_box);
            }
            // Gemini-style points list: [{"point": [y, x], "label": "start"}, …].
            if !a.has_arrow() {
                if let Some(Value::Array(points)) = get(o, &["points"]) {
                    if let Some(p) = gemini_points(points) {
                        a.start = p.start;
                        a.end = p.end;
                    }
                }
            }
            if !a.has_arrow() {
                if let Some((s, e)) = get(o, ARROW_KEYS).and_then(arrow) {
                    a.start = Some(s);
                    a.end = Some(e);
                }
            }
            let explicit_none = is_null(o, START_KEYS) || is_null(o, END_KEYS);
            if a.has_arrow() || (explicit_none && !has_nested(o)) {
                return Some(a);
            }
            // Nested objects: fill what is still missing.
            for key in NEST_KEYS {
                if let Some(inner) = get(o, &[key]).and_then(from_value) {
                    return Some(ParsedAnswer {
                        start: a.start.or(inner.start),
                        end: a.end.or(inner.end),
                        bbox: a.bbox.or(inner.bbox),
                    });
                }
            }
            (a.bbox.is_some() || a.start.is_some() || a.end.is_some() || explicit_none).then_some(a)
        }
        _ => None,
    }
}

fn has_nested(o: &serde_json::Map<String, Value>) -> bool {
    NEST_KEYS
        .iter()
        .any(|k| matches!(get(o, &[k]), Some(Value::Object(_))))
}

/// Gemini's `[{"point": [y, x], "label": …}]`: the points labelled start/end, else the first two.
fn gemini_points(points: &[Value]) -> Option<ParsedAnswer> {
    let yx: Vec<(String, [f64; 2])> = points
        .iter()
        .filter_map(|p| {
            let o = p.as_object()?;
            let pt = get(o, &["point"]).and_then(point)?;
            let label = get(o, &["label"])
                .and_then(Value::as_str)
                .unwrap_or("")
                .to_ascii_lowercase();
            Some((label, [pt[1], pt[0]]))
        })
        .collect();
    if yx.len() < 2 {
        return None;
    }
    let find = |words: &[&str]| {
        yx.iter()
            .find(|(l, _)| words.iter().any(|w| l.contains(w)))
            .map(|(_, p)| *p)
    };
    let start = find(&["start", "from", "object"]).unwrap_or(yx[0].1);
    let end = find(&["end", "goal", "target", "to"]).unwrap_or(yx[1].1);
    Some(ParsedAnswer {
        start: Some(start),
        end: Some(end),
        bbox: None,
    })
}

/// Qwen2-VL box tokens and Molmo point tags.
fn from_tokens(text: &str) -> Option<ParsedAnswer> {
    let mut a = ParsedAnswer::default();
    if let Some(i) = text.find("<|box_start|>") {
        let rest = &text[i + "<|box_start|>".len()..];
        let body = rest.split("<|box_end|>").next().unwrap_or(rest);
        let n = numbers_in(body);
        if n.len() == 4 {
            a.bbox = Some(ordered([n[0], n[1], n[2], n[3]]));
        }
    }
    // Molmo: <point x="61.5" y="40.6" alt="…">…</point> or <points x1=".." y1=".." x2=".." y2="..">.
    let mut pts = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("<point") {
        let tag_end = rest[i..].find('>').map_or(rest.len(), |e| i + e);
        let tag = &rest[i..tag_end];
        let attr = |name: &str| -> Option<f64> {
            let pat = format!("{name}=\"");
            let j = tag.find(&pat)? + pat.len();
            tag[j..].split('"').next()?.parse().ok()
        };
        if let (Some(x), Some(y)) = (attr(" x"), attr(" y")) {
            pts.push([x, y]);
        }
        for k in 1..=2 {
            if let (Some(x), Some(y)) = (attr(&format!("x{k}")), attr(&format!("y{k}"))) {
                pts.push([x, y]);
            }
        }
        rest = &rest[tag_end.min(rest.len())..];
        if tag_end == i {
            break;
        }
    }
    if pts.len() >= 2 {
        a.start = Some(pts[0]);
        a.end = Some(pts[1]);
    }
    (a.has_arrow() || a.bbox.is_some()).then_some(a)
}

/// The first two `(x, y)` pairs in prose are start and end; a `[a, b, c, d]` is the box.
fn from_pairs(text: &str) -> Option<ParsedAnswer> {
    let mut pairs = Vec::new();
    let mut quad = None;
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'(' || bytes[i] == b'[' {
            let close = if bytes[i] == b'(' { ')' } else { ']' };
            if let Some(len) = text[i + 1..].find(close) {
                let inner = &text[i + 1..i + 1 + len];
                if inner.len() < 64
                    && inner
                        .chars()
                        .all(|c| c.is_ascii_digit() || " .,-".contains(c))
                {
                    let n = numbers_in(inner);
                    match n.len() {
                        2 => pairs.push([n[0], n[1]]),
                        4 if quad.is_none() => quad = Some(ordered([n[0], n[1], n[2], n[3]])),
                        _ => {}
                    }
                }
            }
        }
        i += 1;
    }
    let a = ParsedAnswer {
        start: pairs.first().copied(),
        end: pairs.get(1).copied(),
        bbox: quad,
    };
    (a.has_arrow() || a.bbox.is_some()).then_some(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arrow_of(text: &str) -> ([f64; 2], [f64; 2]) {
        let a = parse_answer(text).unwrap_or_else(|| panic!("no answer in {text:?}"));
        (
            a.start.unwrap_or_else(|| panic!("no start in {text:?}")),
            a.end.unwrap_or_else(|| panic!("no end in {text:?}")),
        )
    }

    fn bbox_of(text: &str) -> [f64; 4] {
        parse_answer(text)
            .and_then(|a| a.bbox)
            .unwrap_or_else(|| panic!("no bbox in {text:?}"))
    }

    const S: [f64; 2] = [10.0, 20.0];
    const E: [f64; 2] = [30.0, 40.0];

    // The shapes below come from the documented output formats of the models the paper and its
    // users run. Sources:
    // - OpenAI structured outputs (`response_format` json_schema, strict): the answer is the bare
    //   JSON object of the schema (platform.openai.com/docs/guides/structured-outputs; the same
    //   request shape is documented by OpenRouter, openrouter.ai/docs/structured-outputs).
    // - GPT-4o without a schema: "JSON mode" answers and chat answers wrap JSON in a ```json fence or
    //   in a sentence (OpenAI's prompting guides; the GPT-4o arrows in the paper are such answers).
    // - Qwen2.5-VL grounding: a JSON list `[{"bbox_2d": [x1, y1, x2, y2], "label": "..."}]` in a
    //   ```json fence, absolute pixel coordinates; points as `{"point_2d": [x, y], "label": ...}`
    //   (Qwen2.5-VL cookbooks, spatial understanding; learnopencv.com/object-detection-with-vlms-ft-qwen2-5-vl).
    // - Qwen2-VL: `<|object_ref_start|>cup<|object_ref_end|><|box_start|>(x1,y1),(x2,y2)<|box_end|>`
    //   on 0–1000 (Qwen2-VL model card; docs.rs/car-inference parse_boxes).
    // - Gemini: `[{"box_2d": [ymin, xmin, ymax, xmax], "label": ...}]` on 0–1000, and points as
    //   `[{"point": [y, x], "label": ...}]` (ai.google.dev/gemini-api/docs/vision, object detection
    //   and pointing; quoted in huggingface.co/google/gemma-3-4b-it/discussions/38).
    // - Molmo: `<point x="61.5" y="40.6" alt="cup">cup</point>` and `<points x1=.. y1=.. x2=.. y2=..>`
    //   in percent (allenai/Molmo model card).
    // - Small local models served by llama.cpp / Ollama: JSON with prose around it, single quotes,
    //   trailing commas, comments, alias keys, `(x, y)` pairs in prose (observed answers of
    //   LLaVA-style models; the JSON-repair cases are those llama.cpp's grammar-free mode produces).

    #[test]
    fn s01_bare_json_structured_output() {
        // OpenAI structured outputs.
        let t = r#"{"start": [10, 20], "end": [30, 40], "bbox": [1, 2, 3, 4]}"#;
        assert_eq!(arrow_of(t), (S, E));
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn s02_json_code_fence() {
        // GPT-4o chat answer without a schema.
        let t = "```json\n{\"start\": [10, 20], \"end\": [30, 40]}\n```";
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s03_fence_without_language() {
        let t = "Here you go:\n```\n{\"start\":[10,20],\"end\":[30,40]}\n```\nLet me know!";
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s04_json_inside_prose() {
        // GPT-4o / LLaVA: a sentence, the JSON, a sentence.
        let t = "The cup is on the left. Answer: {\"start\": [10, 20], \"end\": [30, 40], \"bbox\": [5, 15, 15, 25]} — it should move right.";
        assert_eq!(arrow_of(t), (S, E));
        assert_eq!(bbox_of(t), [5.0, 15.0, 15.0, 25.0]);
    }

    #[test]
    fn s05_start_point_end_point_aliases() {
        let t = r#"{"start_point": [10, 20], "end_point": [30, 40]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s06_from_to_aliases_with_xy_objects() {
        let t = r#"{"from": {"x": 10, "y": 20}, "to": {"x": 30, "y": 40}}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s07_swapped_key_order_and_camel_case() {
        let t = r#"{"boundingBox": [1,2,3,4], "endPoint": {"y": 40, "x": 30}, "startPoint": {"y": 20, "x": 10}}"#;
        assert_eq!(arrow_of(t), (S, E));
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn s08_nested_arrow_object() {
        let t = r#"{"arrow": {"start": [10, 20], "end": [30, 40]}, "bbox": [1, 2, 3, 4], "reasoning": "..."}"#;
        assert_eq!(arrow_of(t), (S, E));
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn s09_arrow_as_two_points() {
        let t = r#"{"arrow": [[10, 20], [30, 40]], "box": [1, 2, 3, 4]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s10_arrow_as_four_numbers() {
        let t = r#"{"arrow": [10, 20, 30, 40]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s11_qwen25_bbox_2d_detection_list() {
        // Qwen2.5-VL grounding output (pixels), in a fence.
        let t = "```json\n[\n\t{\"bbox_2d\": [135, 114, 1016, 672], \"label\": \"cup\"}\n]\n```";
        assert_eq!(bbox_of(t), [135.0, 114.0, 1016.0, 672.0]);
        assert!(!parse_answer(t).unwrap().has_arrow());
    }

    #[test]
    fn s12_qwen25_point_2d_start_and_end() {
        // Qwen2.5-VL pointing output, one point per role.
        let t = r#"{"start": {"point_2d": [10, 20], "label": "cup"}, "end": {"point_2d": [30, 40], "label": "plate"}}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s13_qwen2_box_tokens() {
        // Qwen2-VL grounding tokens (0–1000).
        let t = "<|object_ref_start|>the cup<|object_ref_end|><|box_start|>(100,200),(300,400)<|box_end|>";
        assert_eq!(bbox_of(t), [100.0, 200.0, 300.0, 400.0]);
    }

    #[test]
    fn s14_gemini_box_2d_is_y_first() {
        // Gemini detection: [ymin, xmin, ymax, xmax] on 0–1000.
        let t = "```json\n[{\"box_2d\": [200, 100, 400, 300], \"label\": \"cup\"}]\n```";
        assert_eq!(bbox_of(t), [100.0, 200.0, 300.0, 400.0]);
    }

    #[test]
    fn s15_gemini_points_are_y_first() {
        // Gemini pointing: [{"point": [y, x], "label": ...}].
        let t = r#"{"points": [{"point": [20, 10], "label": "start: cup"}, {"point": [40, 30], "label": "end: plate"}]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s16_molmo_point_tags() {
        // Molmo: <points x1 y1 x2 y2> in percent.
        let t =
            r#"<points x1="10" y1="20" x2="30" y2="40" alt="cup to plate">cup to plate</points>"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s17_xy_pairs_in_prose() {
        // LLaVA-style prose answer.
        let t = "The arrow starts at (10, 20) on the cup and ends at (30, 40) on the plate.";
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s18_single_quotes_and_trailing_commas() {
        // Python-dict-like output of small local models.
        let t = "{'start': [10, 20], 'end': [30, 40],}";
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s19_numbers_as_strings_and_point_strings() {
        let t = r#"{"start": "(10, 20)", "end": ["30", "40px"]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s20_bbox_as_named_sides() {
        let t = r#"{"start": [10, 20], "end": [30, 40], "bbox": {"x_min": 3, "y_min": 4, "x_max": 1, "y_max": 2}}"#;
        // Sides given the wrong way round are reordered.
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
        let t = r#"{"start": [10, 20], "end": [30, 40], "bbox": {"x": 1, "y": 2, "width": 2, "height": 2}}"#;
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn s21_explicit_null_means_no_arrow() {
        // The template's own "cannot see it" answer.
        let a = parse_answer(r#"{"start": null, "end": null, "bbox": null}"#).unwrap();
        assert!(!a.has_arrow());
        assert_eq!(a.bbox, None);
    }

    #[test]
    fn s22_nothing_parseable() {
        assert_eq!(parse_answer(""), None);
        assert_eq!(parse_answer("   "), None);
        assert_eq!(
            parse_answer("I'm sorry, I can't help with identifying that."),
            None
        );
        // Malformed JSON with no recoverable structure.
        assert_eq!(parse_answer(r#"{"start": [10, "end": }"#), None);
    }

    #[test]
    fn s23_wrapped_under_answer_with_comments() {
        let t = "{\n  \"answer\": {\n    \"start\": [10, 20], // the cup\n    \"end\": [30, 40] // the plate\n  }\n}";
        assert_eq!(arrow_of(t), (S, E));
    }

    #[test]
    fn s24_bbox_as_two_corners_and_a_prose_box() {
        let t = r#"{"start": [10, 20], "end": [30, 40], "bbox": [[1, 2], [3, 4]]}"#;
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
        let t = "Box [1, 2, 3, 4]; the arrow goes from (10, 20) to (30, 40).";
        assert_eq!(arrow_of(t), (S, E));
        assert_eq!(bbox_of(t), [1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn s25_bare_two_point_list_and_target_alias() {
        assert_eq!(arrow_of("[[10, 20], [30, 40]]"), (S, E));
        let t = r#"{"object_center": [10, 20], "target": [30, 40]}"#;
        assert_eq!(arrow_of(t), (S, E));
    }
}
