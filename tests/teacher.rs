//! The frozen MiniLM teacher reproduces the reference sentence embeddings of
//! `tests/fixtures/minilm_reference.json` (written by `scripts/minilm_reference.py`).
//! Needs the model files: run `scripts/fetch-minilm.sh` (or set LILAC_MINILM_DIR).

use lilac_core::teacher::{default_teacher_dir, MiniLmTeacher, TEACHER_DIM, TEACHER_FILES};

#[derive(serde::Deserialize)]
struct Reference {
    sentences: Vec<Sentence>,
}

#[derive(serde::Deserialize)]
struct Sentence {
    text: String,
    embedding: Vec<f32>,
}

fn cosine(a: &[f32], b: &[f32]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum();
    let na: f64 = a.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    dot / (na * nb)
}

#[test]
fn minilm_matches_reference_embeddings() {
    let dir = default_teacher_dir();
    for f in TEACHER_FILES {
        assert!(
            dir.join(f).is_file(),
            "MiniLM teacher missing: {} not found. Run scripts/fetch-minilm.sh (or set LILAC_MINILM_DIR).",
            dir.join(f).display()
        );
    }
    let teacher = MiniLmTeacher::load(&dir).expect("load teacher");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/minilm_reference.json"
    ))
    .expect("read fixture");
    let reference: Reference = serde_json::from_str(&text).expect("parse fixture");
    assert!(reference.sentences.len() >= 5);
    let mut embeddings = Vec::new();
    for s in &reference.sentences {
        let e = teacher.embed(&s.text).expect("embed");
        assert_eq!(e.len(), TEACHER_DIM);
        let norm: f64 = e.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4, "{:?}: norm {norm}", s.text);
        let c = cosine(&e, &s.embedding);
        assert!(
            c >= 0.9999,
            "{:?}: cosine to reference {c:.6} < 0.9999",
            s.text
        );
        embeddings.push(e);
    }
    // Different sentences give different embeddings (the check above is not satisfied by a constant).
    assert!(cosine(&embeddings[0], &embeddings[2]) < 0.9);
}
