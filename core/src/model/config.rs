//! [`LilacConfig`]: everything that defines a LILAC flow model (stored inside every checkpoint), its
//! presets, and [`LilacConfig::validate`].
//!
//! Its own module so that the model ([`super::lilac`]) and its input batches ([`super::batch`]) both
//! depend on it, and not on each other.

use serde::{Deserialize, Serialize};

use super::{cross_modal_adapter, image_encoder, semantic_alignment_decoder, text_encoder};

/// How class distributions become coordinates at inference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecodeMode {
    /// The most likely class.
    Argmax,
    /// The expectation of the class under the softmax (sub-pixel).
    Expected,
}

/// Everything that defines a LILAC model; stored inside every checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LilacConfig {
    /// Preset name (`small`, `tiny`).
    pub name: String,
    pub image: image_encoder::Config,
    pub text: text_encoder::Config,
    pub adapter: cross_modal_adapter::Config,
    pub decoder: semantic_alignment_decoder::Config,
    /// Whether the visual prompt is drawn into the vp channels (false: the `w/o VP` ablation).
    pub use_vp: bool,
    /// Decoding chosen by validation ADE.
    pub decode: DecodeMode,
    /// Classify each step's displacement relative to the arrow baseline's step (the arrow's vector over
    /// H − 1 steps) instead of relative to zero, so "follow the arrow" is the zero-residual default
    /// and the model learns corrections to it. Off in checkpoints that predate it.
    #[serde(default)]
    pub arrow_residual: bool,
}

impl LilacConfig {
    /// The default model: 128 px input, patch 16 (64 visual tokens), d = 128, 3 encoder + 3 decoder layers.
    pub fn small() -> Self {
        Self::preset("small", 128, 16, 128, 4, 3, 3, 1)
    }

    /// A tiny model for tests: 32 px input, patch 8, d = 16.
    pub fn tiny() -> Self {
        let mut c = Self::preset("tiny", 32, 8, 16, 2, 1, 1, 1);
        c.text.word_vocab = 64;
        c.text.trigram_vocab = 64;
        c.text.max_tokens = 8;
        c
    }

    /// A preset by name.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "small" => Some(Self::small()),
            "tiny" => Some(Self::tiny()),
            _ => None,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn preset(
        name: &str,
        input_size: usize,
        patch: usize,
        d: usize,
        heads: usize,
        enc_layers: usize,
        dec_layers: usize,
        text_layers: usize,
    ) -> Self {
        let teacher_dim = 384;
        Self {
            name: name.to_string(),
            image: image_encoder::Config {
                input_size,
                patch,
                d_model: d,
            },
            text: text_encoder::Config {
                word_vocab: 1024,
                trigram_vocab: 2048,
                max_tokens: 16,
                trigrams_per_word: 8,
                d_model: d,
                layers: text_layers,
                heads,
                d_ff: 2 * d,
                sentence_dim: teacher_dim,
            },
            adapter: cross_modal_adapter::Config {
                d_model: d,
                layers: enc_layers,
                heads,
                d_ff: 4 * d,
            },
            decoder: semantic_alignment_decoder::Config {
                d_model: d,
                layers: dec_layers,
                heads,
                d_ff: 4 * d,
                horizon: crate::DEFAULT_HORIZON,
                bins_x: input_size,
                bins_y: input_size,
                sentence_dim: teacher_dim,
                prompt_features: super::cross_modal_adapter::PROMPT_FEATURES,
            },
            use_vp: true,
            decode: DecodeMode::Expected,
            arrow_residual: false,
        }
    }

    /// Checks that the parts agree with each other.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let d = self.image.d_model;
        if self.text.d_model != d || self.adapter.d_model != d || self.decoder.d_model != d {
            return Err("all components must share one d_model".into());
        }
        if self.image.patch == 0 || !self.image.input_size.is_multiple_of(self.image.patch) {
            return Err(format!(
                "input_size {} is not a multiple of patch {}",
                self.image.input_size, self.image.patch
            ));
        }
        if self.decoder.horizon < 2 {
            return Err(format!(
                "horizon must be at least 2, got {}",
                self.decoder.horizon
            ));
        }
        if self.decoder.bins_x < 2 || self.decoder.bins_y < 2 || self.text.max_tokens == 0 {
            return Err("bins and max_tokens must be positive".into());
        }
        for (what, heads) in [
            ("text", self.text.heads),
            ("adapter", self.adapter.heads),
            ("decoder", self.decoder.heads),
        ] {
            if heads == 0 || !d.is_multiple_of(heads) {
                return Err(format!(
                    "{what}: d_model {d} is not divisible by {heads} heads"
                ));
            }
        }
        Ok(())
    }
}
