//! [`LilacConfig`]: everything that defines a LILAC flow model (stored inside every checkpoint), its
//! presets, and [`LilacConfig::validate`] with one [`ConfigError`] variant per way the parts can
//! disagree.
//!
//! Its own module so that the model ([`super::lilac`]) and its input batches ([`super::batch`]) both
//! depend on it, and not on each other.

use serde::{Deserialize, Serialize};

use crate::baselines::ArrowProfile;

use super::{cross_modal_adapter, image_encoder, semantic_alignment_decoder, text_encoder};

/// Why a [`LilacConfig`] is not a buildable model.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// A component's `d_model` differs from the image encoder's.
    #[error("all components must share one d_model")]
    DModel {
        component: &'static str,
        d_model: usize,
        image: usize,
    },
    #[error("input_size {input_size} is not a multiple of patch {patch}")]
    Patch { input_size: usize, patch: usize },
    #[error("horizon must be at least 2, got {0}")]
    Horizon(usize),
    /// `arrow_anchor` anchors the classes of trusted arrows, so it needs the trust input and the
    /// arrow residual.
    #[error("arrow_anchor needs trust_input and arrow_residual")]
    Anchor,
    /// `decoder.trusted_head` selects a head by the trust flag, so it needs the trust input and the
    /// class head.
    #[error("decoder.trusted_head needs trust_input and the class head")]
    TrustedHead,
    /// `decoder.text_features` is neither 0 nor the text encoder's width.
    #[error("decoder.text_features = {value}, but the pooled instruction has {expected} values")]
    TextFeatures { value: usize, expected: usize },
    /// Fewer than two classes along `axis` (`bins_x` or `bins_y`).
    #[error("bins and max_tokens must be positive")]
    Bins { axis: &'static str, bins: usize },
    /// `text.max_tokens` is zero.
    #[error("bins and max_tokens must be positive")]
    MaxTokens,
    #[error("{component}: d_model {d_model} is not divisible by {heads} heads")]
    Heads {
        component: &'static str,
        d_model: usize,
        heads: usize,
    },
    /// The prompt inputs of the adapter or the decoder do not match the arrow features the batch
    /// builds (with or without the trust flag).
    #[error(
        "{component}.prompt_features = {value}, but the arrow features have {expected} values"
    )]
    PromptFeatures {
        component: &'static str,
        value: usize,
        expected: usize,
    },
    /// A field that sizes memory (or divides) lies outside its accepted range.
    #[error("{field} = {value} is outside the accepted range {min}..={max}")]
    OutOfRange {
        field: &'static str,
        value: usize,
        min: usize,
        max: usize,
    },
}

/// Checks that every field in `fields` lies in its `min..=max`; the first that does not is named.
pub fn check_ranges(fields: &[(&'static str, usize, usize, usize)]) -> Result<(), ConfigError> {
    for &(field, value, min, max) in fields {
        if !(min..=max).contains(&value) {
            return Err(ConfigError::OutOfRange {
                field,
                value,
                min,
                max,
            });
        }
    }
    Ok(())
}

/// How class distributions become coordinates at inference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecodeMode {
    /// The most likely class.
    Argmax,
    /// The expectation of the class under the softmax (sub-pixel). Where the distribution has two
    /// modes (follow the arrow, or correct it) this lands between them.
    Expected,
    /// The expectation within ±[`LOCAL_DECODE_RADIUS`] classes of the most likely class: sub-pixel
    /// like `Expected`, but it commits to one mode instead of averaging two.
    LocalExpected,
}

/// Half-width (classes) of the window of [`DecodeMode::LocalExpected`].
pub const LOCAL_DECODE_RADIUS: usize = 3;

impl DecodeMode {
    /// Every decoding, in the order validation tries them.
    pub const ALL: [DecodeMode; 3] = [
        DecodeMode::Argmax,
        DecodeMode::Expected,
        DecodeMode::LocalExpected,
    ];

    /// Parses `argmax`, `expected` or `local_expected`.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "argmax" => Some(DecodeMode::Argmax),
            "expected" => Some(DecodeMode::Expected),
            "local_expected" | "local-expected" => Some(DecodeMode::LocalExpected),
            _ => None,
        }
    }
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
    /// Decoding for a trusted arrow (one a person drew or corrected, or the error-free one), where
    /// it differs from `decode`. Where the arrow may be wrong, the expected class hedges between
    /// "follow it" and "correct it", which is right on average; a trusted arrow is better followed
    /// with a decoding that commits to the most likely correction (`local_expected`). Chosen on the
    /// val split (`docs/results.md`); absent in checkpoints that predate it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decode_trusted: Option<DecodeMode>,
    /// Classify each step's displacement relative to the arrow baseline's step (the arrow's vector over
    /// H − 1 steps) instead of relative to zero, so "follow the arrow" is the zero-residual default
    /// and the model learns corrections to it. Off in checkpoints that predate it.
    #[serde(default)]
    pub arrow_residual: bool,
    /// The timing of the arrow baseline that `arrow_residual` corrects: constant speed (the
    /// paper's arrow baseline; checkpoints that predate this field) or rest to rest.
    #[serde(default)]
    pub arrow_profile: ArrowProfile,
    /// Whether the model is told if the arrow is trusted (drawn or corrected by a person; in
    /// training, the error-free arrow) or an MLLM's (possibly wrong): one more prompt feature. A
    /// trusted arrow is then followed rather than hedged against the MLLM's error habits. Off in
    /// checkpoints that predate it.
    #[serde(default)]
    pub trust_input: bool,
    /// For a trusted arrow (needs `trust_input` and `arrow_residual`), classify each step's position
    /// relative to where the arrow baseline puts the point at that step (its start plus the
    /// arrow's progress so far) instead of relative to its current position plus the arrow's step.
    /// Errors of one step then do not carry into the next: a model that is unsure returns to the
    /// arrow rather than drifting from it. An untrusted (MLLM) arrow keeps the step-relative
    /// classes, whose corrections can add up to a path far from a wrong arrow. Off in checkpoints
    /// that predate it.
    #[serde(default)]
    pub arrow_anchor: bool,
}

impl LilacConfig {
    /// The decoding for an arrow that is (or is not) trusted.
    pub fn decode_for(&self, trusted: bool) -> DecodeMode {
        match self.decode_trusted {
            Some(mode) if trusted => mode,
            _ => self.decode,
        }
    }

    /// Turns the trust input on or off, sizing the prompt inputs of the adapter and the decoder.
    pub fn set_trust_input(&mut self, on: bool) {
        let n = super::cross_modal_adapter::PROMPT_FEATURES + usize::from(on);
        self.trust_input = on;
        self.adapter.prompt_features = n;
        if self.decoder.prompt_features > 0 {
            self.decoder.prompt_features = n;
        }
    }

    /// The default model: 128 px input, patch 16 (64 visual tokens), d = 128, 3 encoder + 3 decoder layers.
    pub fn small() -> Self {
        Self::preset("small", 128, 16, 128, 4, 3, 3, 1)
    }

    /// A wider model: as `small` with d = 192 (6 heads of 32), about 2.2 × its compute per layer.
    /// Not the default: see `docs/results.md` (*Model size*) for what it costs in latency.
    pub fn medium() -> Self {
        Self::preset("medium", 128, 16, 192, 6, 3, 3, 1)
    }

    /// A wider and deeper model: d = 256 (8 heads of 32), 4 encoder + 4 decoder layers, about 5 ×
    /// the compute of `small`. Not the default, as `medium`.
    pub fn base() -> Self {
        Self::preset("base", 128, 16, 256, 8, 4, 4, 1)
    }

    /// The presets' names, smallest first (`tiny` is for tests).
    pub const PRESET_NAMES: [&'static str; 4] = ["tiny", "small", "medium", "base"];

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
            "medium" => Some(Self::medium()),
            "base" => Some(Self::base()),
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
                prompt_features: super::cross_modal_adapter::PROMPT_FEATURES,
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
                local_features: false,
                anchor_features: false,
                trusted_head: false,
                text_features: 0,
                head: semantic_alignment_decoder::HeadMode::Classes,
            },
            use_vp: true,
            decode: DecodeMode::Expected,
            decode_trusted: None,
            arrow_residual: false,
            arrow_profile: ArrowProfile::Linear,
            trust_input: false,
            arrow_anchor: false,
        }
    }

    /// Checks that the parts agree with each other.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let d = self.image.d_model;
        for (component, d_model) in [
            ("text", self.text.d_model),
            ("adapter", self.adapter.d_model),
            ("decoder", self.decoder.d_model),
        ] {
            if d_model != d {
                return Err(ConfigError::DModel {
                    component,
                    d_model,
                    image: d,
                });
            }
        }
        if self.image.patch == 0 || !self.image.input_size.is_multiple_of(self.image.patch) {
            return Err(ConfigError::Patch {
                input_size: self.image.input_size,
                patch: self.image.patch,
            });
        }
        if self.decoder.horizon < 2 {
            return Err(ConfigError::Horizon(self.decoder.horizon));
        }
        if self.arrow_anchor && !(self.trust_input && self.arrow_residual) {
            return Err(ConfigError::Anchor);
        }
        if self.decoder.trusted_head
            && !(self.trust_input
                && self.decoder.head == semantic_alignment_decoder::HeadMode::Classes)
        {
            return Err(ConfigError::TrustedHead);
        }
        let text_features = self.decoder.text_features;
        if text_features != 0 && text_features != self.text.d_model {
            return Err(ConfigError::TextFeatures {
                value: text_features,
                expected: self.text.d_model,
            });
        }
        for (axis, bins) in [("x", self.decoder.bins_x), ("y", self.decoder.bins_y)] {
            if bins < 2 {
                return Err(ConfigError::Bins { axis, bins });
            }
        }
        if self.text.max_tokens == 0 {
            return Err(ConfigError::MaxTokens);
        }
        for (component, heads) in [
            ("text", self.text.heads),
            ("adapter", self.adapter.heads),
            ("decoder", self.decoder.heads),
        ] {
            if heads == 0 || !d.is_multiple_of(heads) {
                return Err(ConfigError::Heads {
                    component,
                    d_model: d,
                    heads,
                });
            }
        }
        // Bounds on every field that sizes a tensor or a buffer, far above any real model, so that a
        // corrupt checkpoint is an error instead of an allocation of exabytes or a division by zero.
        let (i, t, a, dc) = (&self.image, &self.text, &self.adapter, &self.decoder);
        check_ranges(&[
            ("image.input_size", i.input_size, 1, 4096),
            ("image.patch", i.patch, 1, 512),
            ("image.d_model", i.d_model, 1, 8192),
            ("text.word_vocab", t.word_vocab, 1, 1 << 22),
            ("text.trigram_vocab", t.trigram_vocab, 1, 1 << 22),
            ("text.max_tokens", t.max_tokens, 1, 4096),
            ("text.trigrams_per_word", t.trigrams_per_word, 1, 256),
            ("text.layers", t.layers, 0, 64),
            ("text.d_ff", t.d_ff, 1, 1 << 16),
            ("text.sentence_dim", t.sentence_dim, 1, 8192),
            ("adapter.layers", a.layers, 0, 64),
            ("adapter.d_ff", a.d_ff, 1, 1 << 16),
            ("decoder.layers", dc.layers, 0, 64),
            ("decoder.d_ff", dc.d_ff, 1, 1 << 16),
            ("decoder.horizon", dc.horizon, 2, 1024),
            ("decoder.bins_x", dc.bins_x, 2, 1 << 16),
            ("decoder.bins_y", dc.bins_y, 2, 1 << 16),
            ("decoder.sentence_dim", dc.sentence_dim, 1, 8192),
            ("decoder.prompt_features", dc.prompt_features, 0, 1 << 16),
        ])?;
        let expected = super::cross_modal_adapter::PROMPT_FEATURES + usize::from(self.trust_input);
        for (component, value, optional) in [
            ("adapter", a.prompt_features, false),
            ("decoder", dc.prompt_features, true),
        ] {
            if value != expected && !(optional && value == 0) {
                return Err(ConfigError::PromptFeatures {
                    component,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_each_invalid_field_has_its_error() {
        assert_eq!(LilacConfig::small().validate(), Ok(()));
        for name in LilacConfig::PRESET_NAMES {
            let c = LilacConfig::by_name(name).unwrap();
            assert_eq!(c.name, name);
            assert_eq!(c.validate(), Ok(()), "{name}");
        }
        assert_eq!(LilacConfig::by_name("huge"), None);
        let mut c = LilacConfig::tiny();
        c.adapter.d_model = 8;
        let e = c.validate().unwrap_err();
        assert!(matches!(
            e,
            ConfigError::DModel {
                component: "adapter",
                d_model: 8,
                image: 16
            }
        ));
        assert_eq!(e.to_string(), "all components must share one d_model");

        let mut c = LilacConfig::tiny();
        c.image.patch = 5;
        let e = c.validate().unwrap_err();
        assert_eq!(
            e,
            ConfigError::Patch {
                input_size: 32,
                patch: 5
            }
        );
        assert_eq!(e.to_string(), "input_size 32 is not a multiple of patch 5");

        let mut c = LilacConfig::tiny();
        c.decoder.horizon = 1;
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "horizon must be at least 2, got 1"
        );

        let mut c = LilacConfig::tiny();
        c.decoder.bins_y = 1;
        let e = c.validate().unwrap_err();
        assert_eq!(e, ConfigError::Bins { axis: "y", bins: 1 });
        assert_eq!(e.to_string(), "bins and max_tokens must be positive");
        let mut c = LilacConfig::tiny();
        c.text.max_tokens = 0;
        assert_eq!(c.validate().unwrap_err(), ConfigError::MaxTokens);

        let mut c = LilacConfig::tiny();
        c.decoder.heads = 3;
        let e = c.validate().unwrap_err();
        assert_eq!(
            e.to_string(),
            "decoder: d_model 16 is not divisible by 3 heads"
        );

        let mut c = LilacConfig::tiny();
        c.text.trigrams_per_word = 1 << 40;
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "text.trigrams_per_word = 1099511627776 is outside the accepted range 1..=256"
        );
    }
}
