//! The chat-completions request for one image and instruction.
//!
//! The body follows the OpenAI chat-completions API, which vLLM, llama.cpp's server, Ollama and
//! LM Studio serve too: a system message, then one user message whose content is the image as a
//! `data:image/png;base64,…` URL followed by the prompt text. The prompt is the versioned template
//! `assets/prompts/arrow-v1.txt` with `{instruction}`, `{width}`, `{height}` and `{coordinates}`
//! filled in; its id [`PROMPT_ID`] is recorded with every answer and is part of the cache key, so
//! a new template is a new file with a new id, never an edit of the old one.
//!
//! Where the endpoint supports it, `response_format` carries a JSON schema of
//! `{start: [x, y] | null, end: [x, y] | null, bbox: [x_min, y_min, x_max, y_max] | null}`;
//! otherwise the template's plain instruction asks for the same JSON.

use base64::Engine as _;
use serde_json::{json, Value};

use super::config::EndpointConfig;

/// The id of the prompt template, recorded with every answer.
pub const PROMPT_ID: &str = "arrow-v1";

/// The prompt template (see the module docs).
pub const PROMPT_TEMPLATE: &str = include_str!("../../../assets/prompts/arrow-v1.txt");

/// The system message.
pub const SYSTEM_MESSAGE: &str =
    "You locate objects in images for a robot and answer with JSON only.";

/// The MIME type of an encoded image, from its magic bytes (PNG, JPEG; PNG otherwise).
pub fn image_mime(bytes: &[u8]) -> &'static str {
    if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        "image/jpeg"
    } else {
        "image/png"
    }
}

/// The image as a data URL.
pub fn data_url(image_bytes: &[u8]) -> String {
    format!(
        "data:{};base64,{}",
        image_mime(image_bytes),
        base64::engine::general_purpose::STANDARD.encode(image_bytes)
    )
}

/// The prompt text for an instruction and image size under the endpoint's convention.
pub fn prompt_text(
    endpoint: &EndpointConfig,
    instruction: &str,
    width_px: u32,
    height_px: u32,
) -> String {
    PROMPT_TEMPLATE
        .replace("{width}", &width_px.to_string())
        .replace("{height}", &height_px.to_string())
        .replace(
            "{coordinates}",
            &endpoint.coords.instruction(width_px, height_px),
        )
        // Last, so an instruction containing `{width}` stays as typed.
        .replace("{instruction}", &instruction.replace('"', "'"))
}

/// The JSON schema of the answer (for `response_format`).
pub fn answer_schema() -> Value {
    let point = json!({"type": ["array", "null"], "items": {"type": "number"}, "minItems": 2, "maxItems": 2});
    let bbox = json!({"type": ["array", "null"], "items": {"type": "number"}, "minItems": 4, "maxItems": 4});
    json!({
        "type": "object",
        "properties": {"start": point, "end": point, "bbox": bbox},
        "required": ["start", "end", "bbox"],
        "additionalProperties": false
    })
}

/// The sampling parameters that, with the model and the prompt id, determine the answer (they are
/// part of the cache key).
pub fn parameters(endpoint: &EndpointConfig) -> Value {
    json!({
        "temperature": endpoint.temperature,
        "max_tokens": endpoint.max_tokens,
        "coords": endpoint.coords.as_str(),
        "json_schema": endpoint.json_schema,
    })
}

/// `rgb` as PNG bytes, for a request about an image that has no file (a bundled scene, a frame
/// decoded elsewhere).
pub fn encode_png(rgb: &crate::scene::RgbImage) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(
        rgb.as_raw(),
        rgb.width(),
        rgb.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// The full request body.
pub fn build_request(
    endpoint: &EndpointConfig,
    image_bytes: &[u8],
    instruction: &str,
    width_px: u32,
    height_px: u32,
) -> Value {
    let mut body = json!({
        "model": endpoint.model,
        "temperature": endpoint.temperature,
        "max_tokens": endpoint.max_tokens,
        "messages": [
            {"role": "system", "content": SYSTEM_MESSAGE},
            {"role": "user", "content": [
                {"type": "image_url", "image_url": {"url": data_url(image_bytes)}},
                {"type": "text", "text": prompt_text(endpoint, instruction, width_px, height_px)}
            ]}
        ]
    });
    if endpoint.json_schema {
        body["response_format"] = json!({
            "type": "json_schema",
            "json_schema": {"name": "visual_prompt", "strict": true, "schema": answer_schema()}
        });
    }
    body
}

/// The instruction and the image bytes of a request body built by [`build_request`] (what the test
/// server identifies the episode by). `None` when the body has another shape.
pub fn instruction_and_image(body: &Value) -> Option<(String, Vec<u8>)> {
    let messages = body.get("messages")?.as_array()?;
    let user = messages
        .iter()
        .rev()
        .find(|m| m.get("role").and_then(Value::as_str) == Some("user"))?;
    let parts = user.get("content")?.as_array()?;
    let mut text = None;
    let mut image = None;
    for p in parts {
        match p.get("type").and_then(Value::as_str) {
            Some("text") => text = p.get("text").and_then(Value::as_str),
            Some("image_url") => {
                image = p
                    .get("image_url")
                    .and_then(|u| u.get("url"))
                    .and_then(Value::as_str)
            }
            _ => {}
        }
    }
    let url = image?;
    let b64 = url.split_once(";base64,")?.1;
    let bytes = base64::engine::general_purpose::STANDARD.decode(b64).ok()?;
    // The instruction is the quoted text after "Instruction for the robot: ".
    let text = text?;
    let after = text.split_once("Instruction for the robot: \"")?.1;
    let instruction = after.split_once('"')?.0.to_string();
    Some((instruction, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_has_image_instruction_and_schema_only_when_supported() {
        let mut ep = EndpointConfig::new("http://x/v1/chat/completions", "m");
        let png = [0x89, b'P', b'N', b'G', 1, 2, 3];
        let body = build_request(&ep, &png, "put the cup on the plate", 64, 48);
        assert_eq!(body["model"], "m");
        assert!(body.get("response_format").is_none());
        let url = body["messages"][1]["content"][0]["image_url"]["url"]
            .as_str()
            .unwrap();
        assert!(url.starts_with("data:image/png;base64,"));
        let text = body["messages"][1]["content"][1]["text"].as_str().unwrap();
        assert!(text.contains("64 x 48 pixels"));
        assert!(!text.contains('{') || text.contains("\"start\""));
        let (instr, bytes) = instruction_and_image(&body).unwrap();
        assert_eq!(instr, "put the cup on the plate");
        assert_eq!(bytes, png);
        ep.json_schema = true;
        let body = build_request(&ep, &png, "x", 64, 48);
        assert_eq!(body["response_format"]["type"], "json_schema");
        assert_eq!(
            body["response_format"]["json_schema"]["schema"]["required"][0],
            "start"
        );
    }
}
