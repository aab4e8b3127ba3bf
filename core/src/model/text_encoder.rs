//! The in-checkpoint instruction encoder: hashed words plus hashed character trigrams, a small
//! transformer, and a pooled sentence vector distilled from the frozen MiniLM teacher.
//!
//! It needs no vocabulary file, so the app and the web build run the model from the checkpoint alone.
//! Trigrams make unseen spellings and inflections ("blocks", "bluish") land near known words; the
//! distillation loss pulls the pooled vector towards MiniLM's, so paraphrases land close.

use candle_core::{Result, Tensor};
use candle_nn::{embedding, linear, Embedding, Linear, Module, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::nn::encoder_layer::{self, EncoderLayer};
use crate::nn::layer_norm::{layer_norm, LayerNorm};
use crate::rng::fnv1a;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Hash buckets for whole words (bucket 0 is the "empty instruction" token).
    pub word_vocab: usize,
    /// Hash buckets for character trigrams.
    pub trigram_vocab: usize,
    /// Longest instruction in words; longer ones are cut.
    pub max_tokens: usize,
    /// Trigrams kept per word.
    pub trigrams_per_word: usize,
    pub d_model: usize,
    pub layers: usize,
    pub heads: usize,
    pub d_ff: usize,
    /// Width of the pooled sentence vector (the teacher's, 384).
    pub sentence_dim: usize,
}

/// One tokenized instruction, padded to `max_tokens`.
#[derive(Clone, Debug, PartialEq)]
pub struct TokenizedText {
    /// (L,) word buckets, 0 for padding.
    pub word_ids: Vec<u32>,
    /// (L × K,) trigram buckets, 0 for padding.
    pub trigram_ids: Vec<u32>,
    /// (L × K,) trigram weights, `1 / count` for real trigrams, 0 for padding.
    pub trigram_weights: Vec<f32>,
    /// (L,) 1 for real tokens, 0 for padding; never all zero.
    pub mask: Vec<f32>,
}

/// The lower-cased alphanumeric words of `text`.
pub fn words(text: &str) -> Vec<String> {
    text.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// Tokenizes an instruction for [`TextEncoder`].
pub fn tokenize(cfg: &Config, text: &str) -> TokenizedText {
    let (l, k) = (cfg.max_tokens, cfg.trigrams_per_word);
    let mut out = TokenizedText {
        word_ids: vec![0; l],
        trigram_ids: vec![0; l * k],
        trigram_weights: vec![0.0; l * k],
        mask: vec![0.0; l],
    };
    let ws = words(text);
    if ws.is_empty() || l == 0 {
        if l > 0 {
            out.mask[0] = 1.0;
        }
        return out;
    }
    for (i, w) in ws.iter().take(l).enumerate() {
        out.word_ids[i] = 1 + (fnv1a(w.as_bytes()) % (cfg.word_vocab.max(2) as u64 - 1)) as u32;
        out.mask[i] = 1.0;
        let chars: Vec<char> = std::iter::once('<')
            .chain(w.chars())
            .chain(std::iter::once('>'))
            .collect();
        let tris: Vec<String> = chars
            .windows(3)
            .map(|c| c.iter().collect())
            .take(k)
            .collect();
        let n = tris.len().max(1) as f32;
        for (j, t) in tris.iter().enumerate() {
            out.trigram_ids[i * k + j] =
                1 + (fnv1a(t.as_bytes()) % (cfg.trigram_vocab.max(2) as u64 - 1)) as u32;
            out.trigram_weights[i * k + j] = 1.0 / n;
        }
    }
    out
}

/// Batched [`TokenizedText`] as tensors.
#[derive(Clone, Debug)]
pub struct TextBatch {
    /// (b, L) u32
    pub word_ids: Tensor,
    /// (b, L·K) u32
    pub trigram_ids: Tensor,
    /// (b, L, K, 1) f32
    pub trigram_weights: Tensor,
    /// (b, L) f32
    pub mask: Tensor,
}

impl TextBatch {
    /// The batch, cut after its longest instruction: padding is masked everywhere it is read, so the
    /// positions after the last real token of every text change nothing and are not computed (an
    /// instruction is usually 5–10 of the 16 tokens, and the token count is what a forward costs).
    pub fn new(
        cfg: &Config,
        texts: &[&TokenizedText],
        device: &candle_core::Device,
    ) -> Result<Self> {
        let real = |t: &TokenizedText| t.mask.iter().rposition(|m| *m > 0.0).map_or(1, |i| i + 1);
        let l = texts.iter().map(|t| real(t)).max().unwrap_or(1);
        Self::with_length(cfg, texts, l.clamp(1, cfg.max_tokens), device)
    }

    /// The batch with the first `l` token positions of each text (`cfg.max_tokens`: all of them).
    pub fn with_length(
        cfg: &Config,
        texts: &[&TokenizedText],
        l: usize,
        device: &candle_core::Device,
    ) -> Result<Self> {
        let b = texts.len();
        let k = cfg.trigrams_per_word;
        if l == 0 || l > cfg.max_tokens {
            candle_core::bail!("text length {l} outside 1..={}", cfg.max_tokens);
        }
        let cat_u = |f: &dyn Fn(&TokenizedText) -> &[u32]| {
            texts
                .iter()
                .flat_map(|t| f(t).iter().copied())
                .collect::<Vec<u32>>()
        };
        let cat_f = |f: &dyn Fn(&TokenizedText) -> &[f32]| {
            texts
                .iter()
                .flat_map(|t| f(t).iter().copied())
                .collect::<Vec<f32>>()
        };
        Ok(Self {
            word_ids: Tensor::from_vec(cat_u(&|t| &t.word_ids[..l]), (b, l), device)?,
            trigram_ids: Tensor::from_vec(cat_u(&|t| &t.trigram_ids[..l * k]), (b, l * k), device)?,
            trigram_weights: Tensor::from_vec(
                cat_f(&|t| &t.trigram_weights[..l * k]),
                (b, l, k, 1),
                device,
            )?,
            mask: Tensor::from_vec(cat_f(&|t| &t.mask[..l]), (b, l), device)?,
        })
    }
}

/// Additive key mask (b, 1, 1, n) from a 0/1 mask (b, n).
pub fn key_mask(mask: &Tensor) -> Result<Tensor> {
    let (b, n) = mask.dims2()?;
    // 1 -> 0, 0 -> MASKED
    ((mask.ones_like()? - mask)? * (crate::nn::MASKED as f64))?.reshape((b, 1, 1, n))
}

/// Hashed embeddings → transformer → (tokens, pooled sentence vector).
#[derive(Clone, Debug)]
pub struct TextEncoder {
    cfg: Config,
    words: Embedding,
    trigrams: Embedding,
    pos: Tensor,
    layers: Vec<EncoderLayer>,
    ln: LayerNorm,
    sentence: Linear,
}

impl TextEncoder {
    pub fn new(cfg: Config, vb: VarBuilder) -> Result<Self> {
        let layer_cfg = encoder_layer::Config {
            d_model: cfg.d_model,
            heads: cfg.heads,
            d_ff: cfg.d_ff,
            layer_norm_eps: crate::nn::LAYER_NORM_EPS,
        };
        let layers = EncoderLayer::stack(layer_cfg, cfg.layers, &vb)?;
        Ok(Self {
            cfg,
            words: embedding(cfg.word_vocab, cfg.d_model, vb.pp("words"))?,
            trigrams: embedding(cfg.trigram_vocab, cfg.d_model, vb.pp("trigrams"))?,
            pos: vb.get_with_hints(
                (cfg.max_tokens, cfg.d_model),
                "pos",
                candle_nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )?,
            layers,
            ln: layer_norm(cfg.d_model, crate::nn::LAYER_NORM_EPS, vb.pp("ln"))?,
            sentence: linear(cfg.d_model, cfg.sentence_dim, vb.pp("sentence"))?,
        })
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// Returns the instruction tokens (b, L, d) and the pooled sentence vector (b, sentence_dim)
    /// (unnormalised; [`super::loss::distillation_loss`] compares its direction with the teacher's).
    pub fn forward(&self, text: &TextBatch) -> Result<(Tensor, Tensor)> {
        let (x, _, sentence) = self.forward_pooled(text)?;
        Ok((x, sentence))
    }

    /// As [`Self::forward`], plus the masked mean of the tokens (b, d) the sentence vector is
    /// projected from: (tokens, pooled, sentence).
    pub fn forward_pooled(&self, text: &TextBatch) -> Result<(Tensor, Tensor, Tensor)> {
        let (b, l) = text.word_ids.dims2()?;
        let (k, d) = (self.cfg.trigrams_per_word, self.cfg.d_model);
        let w = self.words.forward(&text.word_ids)?; // (b, L, d)
        let t = self
            .trigrams
            .forward(&text.trigram_ids)?
            .reshape((b, l, k, d))?; // (b, L, K, d)
        let t = t.broadcast_mul(&text.trigram_weights)?.sum(2)?; // (b, L, d)
        let mut x = (w + t)?.broadcast_add(&self.pos.narrow(0, 0, l)?)?; // (b, L, d)
        let km = key_mask(&text.mask)?; // (b, 1, 1, L)
        for layer in &self.layers {
            x = layer.forward(&x, Some(&km))?;
        }
        let x = self.ln.forward(&x)?; // (b, L, d)
        let m = text.mask.unsqueeze(2)?; // (b, L, 1)
        let pooled = x
            .broadcast_mul(&m)?
            .sum(1)?
            .broadcast_div(&m.sum(1)?.clamp(1.0, f64::MAX)?)?; // (b, d)
        let sentence = self.sentence.forward(&pooled)?; // (b, 384)
        Ok((x, pooled, sentence))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> Config {
        Config {
            word_vocab: 64,
            trigram_vocab: 64,
            max_tokens: 4,
            trigrams_per_word: 3,
            d_model: 8,
            layers: 1,
            heads: 2,
            d_ff: 16,
            sentence_dim: 5,
        }
    }

    #[test]
    fn cutting_the_padding_changes_nothing() -> Result<()> {
        let c = Config {
            max_tokens: 8,
            ..cfg()
        };
        let varmap = candle_nn::VarMap::new();
        let vb =
            VarBuilder::from_varmap(&varmap, candle_core::DType::F32, &candle_core::Device::Cpu);
        let enc = TextEncoder::new(c, vb)?;
        let (a, b) = (tokenize(&c, "pick up the cup"), tokenize(&c, "push it"));
        let dev = candle_core::Device::Cpu;
        let cut = TextBatch::new(&c, &[&a, &b], &dev)?;
        let full = TextBatch::with_length(&c, &[&a, &b], 8, &dev)?;
        assert_eq!(cut.word_ids.dims2()?, (2, 4));
        let (xc, sc) = enc.forward(&cut)?;
        let (xf, sf) = enc.forward(&full)?;
        let d = (sc - sf)?.abs()?.max_all()?.to_scalar::<f32>()?;
        assert!(d < 1e-5, "sentence differs by {d}");
        let d = (xc - xf.narrow(1, 0, 4)?)?
            .abs()?
            .broadcast_mul(&cut.mask.unsqueeze(2)?)?
            .max_all()?
            .to_scalar::<f32>()?;
        assert!(d < 1e-5, "tokens differ by {d}");
        Ok(())
    }

    #[test]
    fn tokenize_is_case_insensitive_pads_and_never_empty() {
        let c = cfg();
        let a = tokenize(&c, "Move the RED block!");
        let b = tokenize(&c, "move the red block");
        assert_eq!(a, b);
        assert_eq!(a.mask, vec![1.0, 1.0, 1.0, 1.0]);
        let long = tokenize(&c, "a b c d e f");
        assert_eq!(long.mask.iter().sum::<f32>(), 4.0);
        let empty = tokenize(&c, "  ,, ");
        assert_eq!(empty.mask, vec![1.0, 0.0, 0.0, 0.0]);
        assert_eq!(empty.word_ids[0], 0);
        let one = tokenize(&c, "cup");
        let wsum: f32 = one.trigram_weights[..3].iter().sum();
        assert!((wsum - 1.0).abs() < 1e-6);
    }
}
