//! Text tokenizers: a small built-in word-level vocabulary for the embedded world, and
//! Hugging Face `tokenizer.json` files (through the `tokenizers` crate) for real
//! PaliGemma checkpoints.

use std::collections::HashMap;
use std::path::Path;

use crate::error::{BackboneError, Result};

/// Turns an instruction into token ids.
pub trait TextTokenizer: Send + Sync + std::fmt::Debug {
    /// Token ids of `text` (no padding).
    fn encode(&self, text: &str) -> Result<Vec<u32>>;

    /// Size of the vocabulary (ids are `0..vocab_size`).
    fn vocab_size(&self) -> usize;

    /// The id used to pad sequences to a fixed length.
    fn pad_id(&self) -> u32;

    /// `text` encoded and padded (or cut) to exactly `length` ids, with a mask that is
    /// `true` for real tokens. Errors when `text` needs more than `length` tokens, so that
    /// an instruction is never silently truncated.
    fn encode_padded(&self, text: &str, length: usize) -> Result<(Vec<u32>, Vec<bool>)> {
        let mut ids = self.encode(text)?;
        if ids.len() > length {
            return Err(BackboneError::Invalid(format!(
                "the instruction `{}` has {} tokens, more than the model's {length} text positions",
                vlia_core::excerpt::excerpt(text),
                ids.len()
            )));
        }
        let valid: Vec<bool> = (0..length).map(|i| i < ids.len()).collect();
        ids.resize(length, self.pad_id());
        Ok((ids, valid))
    }
}

/// Whitespace-split, lowercased words from a fixed vocabulary. Ids: 0 = `<pad>`,
/// 1 = `<unk>` (any word outside the vocabulary), then the words in the given order.
#[derive(Clone, Debug, PartialEq)]
pub struct WordTokenizer {
    ids: HashMap<String, u32>,
    size: usize,
}

impl WordTokenizer {
    pub const PAD: u32 = 0;
    pub const UNK: u32 = 1;

    /// A tokenizer for `words` (duplicates are ignored).
    pub fn new<S: AsRef<str>>(words: &[S]) -> Self {
        let mut ids = HashMap::new();
        for w in words {
            let next = ids.len() as u32 + 2;
            ids.entry(w.as_ref().to_lowercase()).or_insert(next);
        }
        let size = ids.len() + 2;
        WordTokenizer { ids, size }
    }
}

impl TextTokenizer for WordTokenizer {
    fn encode(&self, text: &str) -> Result<Vec<u32>> {
        Ok(text
            .split_whitespace()
            .map(|w| *self.ids.get(&w.to_lowercase()).unwrap_or(&Self::UNK))
            .collect())
    }

    fn vocab_size(&self) -> usize {
        self.size
    }

    fn pad_id(&self) -> u32 {
        Self::PAD
    }
}

/// A Hugging Face `tokenizer.json`.
#[derive(Debug)]
pub struct HfTokenizer {
    inner: tokenizers::Tokenizer,
    pad_id: u32,
}

impl HfTokenizer {
    /// Loads `path`. The pad id is the tokenizer's `<pad>` token when it has one, else 0.
    pub fn from_file(path: &Path) -> Result<Self> {
        let inner = tokenizers::Tokenizer::from_file(path).map_err(|e| BackboneError::BadFile {
            path: path.to_path_buf(),
            message: format!("not a tokenizer.json: {e}"),
        })?;
        let pad_id = inner.token_to_id("<pad>").unwrap_or(0);
        Ok(HfTokenizer { inner, pad_id })
    }
}

impl TextTokenizer for HfTokenizer {
    fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let encoding = self.inner.encode(text, false).map_err(|e| {
            BackboneError::Invalid(format!(
                "cannot tokenize `{}`: {e}",
                vlia_core::excerpt::excerpt(text)
            ))
        })?;
        Ok(encoding.get_ids().to_vec())
    }

    fn vocab_size(&self) -> usize {
        self.inner.get_vocab_size(true)
    }

    fn pad_id(&self) -> u32 {
        self.pad_id
    }
}

/// PaliGemma's prompt on a Hugging Face `tokenizer.json` of its kind: `<bos>`, the
/// prompt, then `"\n"`, tokenized as one string without further special tokens, exactly
/// as transformers' `PaliGemmaProcessor` builds the text after the image tokens. (The
/// image tokens themselves are not ids here: VLIA puts image embeddings in their place,
/// and the whole prefix attends bidirectionally.)
#[derive(Debug)]
pub struct PaliGemmaTokenizer {
    inner: HfTokenizer,
    bos: String,
}

impl PaliGemmaTokenizer {
    pub const BOS: &str = "<bos>";

    /// Loads `path`, which must have a `<bos>` token.
    pub fn from_file(path: &Path) -> Result<Self> {
        let inner = HfTokenizer::from_file(path)?;
        if inner.inner.token_to_id(Self::BOS).is_none() {
            return Err(BackboneError::BadFile {
                path: path.to_path_buf(),
                message: format!(
                    "this tokenizer has no `{}` token, which PaliGemma prompts start with",
                    Self::BOS
                ),
            });
        }
        Ok(PaliGemmaTokenizer {
            inner,
            bos: Self::BOS.to_string(),
        })
    }
}

impl TextTokenizer for PaliGemmaTokenizer {
    fn encode(&self, text: &str) -> Result<Vec<u32>> {
        self.inner.encode(&format!("{}{text}\n", self.bos))
    }

    fn vocab_size(&self) -> usize {
        self.inner.vocab_size()
    }

    fn pad_id(&self) -> u32 {
        self.inner.pad_id()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn word_tokenizer_maps_known_and_unknown_words() {
        let t = WordTokenizer::new(&["put", "the", "red", "cube", "on", "plate", "the"]);
        assert_eq!(t.vocab_size(), 8);
        assert_eq!(
            t.encode("Put the red cube on the plate").unwrap(),
            vec![2, 3, 4, 5, 6, 3, 7]
        );
        assert_eq!(
            t.encode("put the blue cube").unwrap(),
            vec![2, 3, WordTokenizer::UNK, 5]
        );
        let (ids, valid) = t.encode_padded("put the cube", 5).unwrap();
        assert_eq!(ids, vec![2, 3, 5, 0, 0]);
        assert_eq!(valid, vec![true, true, true, false, false]);
        let err = t
            .encode_padded("put the red cube on the plate", 4)
            .unwrap_err()
            .to_string();
        assert!(err.contains("7 tokens, more than the model's 4"), "{err}");
    }
}

#[cfg(test)]
mod hf_tests {
    use super::*;

    /// A fixture folder's `expected.json`: the vocabulary size and, per probe, the text
    /// (under `text_key`) with the ids the Python libraries gave.
    fn expected(folder: &str, text_key: &str) -> (u64, Vec<(String, Vec<u32>)>) {
        let text = std::fs::read_to_string(fixture(folder, "expected.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let probes = json["probes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|probe| {
                let ids = probe["ids"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap() as u32)
                    .collect();
                (probe[text_key].as_str().unwrap().to_string(), ids)
            })
            .collect();
        (json["vocab_size"].as_u64().unwrap(), probes)
    }

    fn fixture(folder: &str, file: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures")
            .join(folder)
            .join(file)
    }

    #[test]
    fn hf_tokenizer_matches_the_python_library() {
        let t = HfTokenizer::from_file(&fixture("tokenizer", "tokenizer.json")).unwrap();
        let (vocab_size, probes) = expected("tokenizer", "text");
        assert_eq!(t.vocab_size() as u64, vocab_size);
        assert_eq!(t.pad_id(), 0);
        for (text, ids) in probes {
            assert_eq!(t.encode(&text).unwrap(), ids, "{text}");
        }
        let err = HfTokenizer::from_file(&fixture("tokenizer", "expected.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a tokenizer.json"), "{err}");
    }

    #[test]
    fn paligemma_prompts_match_the_transformers_processor() {
        // fixtures/make_gemma_tokenizer.py: a Gemma-type tokenizer.json made locally and
        // the ids transformers' PaliGemmaProcessor gives after the image tokens.
        let t =
            PaliGemmaTokenizer::from_file(&fixture("gemma_tokenizer", "tokenizer.json")).unwrap();
        let (vocab_size, probes) = expected("gemma_tokenizer", "prompt");
        assert_eq!(t.vocab_size() as u64, vocab_size);
        assert_eq!(t.pad_id(), 0);
        assert!(probes.len() >= 8);
        let bos = t.inner.inner.token_to_id(PaliGemmaTokenizer::BOS).unwrap();
        for (prompt, ids) in probes {
            assert_eq!(ids[0], bos, "{prompt}");
            assert_eq!(t.encode(&prompt).unwrap(), ids, "{prompt}");
        }
        // The BPE fixture of the test above has no <bos>.
        let err = PaliGemmaTokenizer::from_file(&fixture("tokenizer", "tokenizer.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("no `<bos>` token"), "{err}");
    }
}
