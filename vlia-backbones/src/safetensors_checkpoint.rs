//! A safetensors checkpoint as Hugging Face publishes it: one `model.safetensors`, or a
//! `model.safetensors.index.json` whose `weight_map` names the shard file of every tensor
//! (`model-00001-of-00003.safetensors`, ...).
//!
//! Only the headers are read when the checkpoint is opened. Each tensor is read from its
//! file when it is asked for and converted to f32 there, so a load holds the model and one
//! tensor in flight, never a second copy of the checkpoint. Positioned reads stand in for
//! a memory map: a map needs `unsafe`, which this workspace forbids, and it would gain
//! nothing here, since every tensor is read once and converted (f16 and bf16 to f32) into
//! a buffer of its own anyway.

use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Component, Path, PathBuf};

use burn::tensor::{DType, TensorData};
use safetensors::Dtype;
use safetensors::tensor::Metadata;
use serde::Deserialize;

use crate::error::{BackboneError, Result};

/// The single-file checkpoint's name in a Hugging Face folder.
pub const SINGLE_FILE: &str = "model.safetensors";
/// The index of a sharded checkpoint.
pub const INDEX_FILE: &str = "model.safetensors.index.json";

/// safetensors' own bound on a header (the crate refuses larger ones).
const MAX_HEADER_BYTES: u64 = 100_000_000;

/// Where one tensor lies.
#[derive(Clone, Debug)]
struct TensorLocation {
    file: usize,
    dtype: Dtype,
    shape: Vec<usize>,
    /// Absolute byte offset in the file, and length.
    start: u64,
    len: usize,
}

/// The tensors of a checkpoint, read on demand.
#[derive(Debug)]
pub struct SafetensorsCheckpoint {
    /// What was opened (a folder or a file), for messages.
    root: PathBuf,
    files: Vec<(PathBuf, File)>,
    tensors: BTreeMap<String, TensorLocation>,
    /// The buffer reads go through.
    chunk: RefCell<Vec<u8>>,
    /// The header's `__metadata__` strings, of every file (later files win on a clash).
    header_metadata: HashMap<String, String>,
}

#[derive(Deserialize)]
struct ShardIndex {
    weight_map: BTreeMap<String, String>,
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> BackboneError + '_ {
    move |source| BackboneError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn bad(path: &Path, message: String) -> BackboneError {
    BackboneError::BadFile {
        path: path.to_path_buf(),
        message,
    }
}

impl SafetensorsCheckpoint {
    /// Opens the checkpoint in a Hugging Face folder: the sharded layout when
    /// `model.safetensors.index.json` is there, else `model.safetensors`.
    pub fn open_dir(dir: &Path) -> Result<Self> {
        let index = dir.join(INDEX_FILE);
        if index.is_file() {
            Self::open_index(&index)
        } else {
            let single = dir.join(SINGLE_FILE);
            if !single.is_file() {
                return Err(bad(
                    dir,
                    format!("neither {SINGLE_FILE} nor {INDEX_FILE} is in this folder"),
                ));
            }
            Self::open_file(&single)
        }
    }

    /// Opens one safetensors file.
    pub fn open_file(path: &Path) -> Result<Self> {
        let mut checkpoint = SafetensorsCheckpoint {
            root: path.to_path_buf(),
            files: Vec::new(),
            tensors: BTreeMap::new(),
            chunk: RefCell::new(Vec::new()),
            header_metadata: HashMap::new(),
        };
        for (name, location) in checkpoint.add_file(path)? {
            checkpoint.tensors.insert(name, location);
        }
        Ok(checkpoint)
    }

    /// Opens a sharded checkpoint from its index. Every tensor must be in the shard the
    /// index names, and every shard's tensors must be in the index.
    pub fn open_index(index_path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(index_path).map_err(io_error(index_path))?;
        let index: ShardIndex = serde_json::from_str(&text).map_err(|e| {
            bad(
                index_path,
                format!(
                    "not a safetensors index (a `weight_map` of tensor name to shard file): {e}"
                ),
            )
        })?;
        let dir = index_path.parent().unwrap_or(Path::new("."));
        let mut shards: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for (tensor, shard) in &index.weight_map {
            // Shards lie beside the index; a path out of the folder is refused, not followed.
            let components: Vec<Component> = Path::new(shard).components().collect();
            if !matches!(components.as_slice(), [Component::Normal(_)]) {
                return Err(bad(
                    index_path,
                    format!(
                        "tensor `{tensor}` is mapped to `{shard}`, which is not a file name in this folder"
                    ),
                ));
            }
            shards.entry(shard).or_default().push(tensor);
        }
        let mut checkpoint = SafetensorsCheckpoint {
            root: index_path.to_path_buf(),
            files: Vec::new(),
            tensors: BTreeMap::new(),
            chunk: RefCell::new(Vec::new()),
            header_metadata: HashMap::new(),
        };
        for (shard, listed) in shards {
            let path = dir.join(shard);
            let mut found: BTreeMap<String, TensorLocation> =
                checkpoint.add_file(&path)?.into_iter().collect();
            for tensor in listed {
                let Some(location) = found.remove(tensor) else {
                    return Err(bad(
                        index_path,
                        format!("the index puts `{tensor}` in {shard}, which does not hold it"),
                    ));
                };
                checkpoint.tensors.insert(tensor.to_string(), location);
            }
            if let Some(extra) = found.keys().next() {
                return Err(bad(
                    &path,
                    format!(
                        "this shard holds `{extra}`{}, which the index does not list",
                        if found.len() > 1 {
                            format!(" and {} more tensors", found.len() - 1)
                        } else {
                            String::new()
                        }
                    ),
                ));
            }
        }
        Ok(checkpoint)
    }

    /// Reads `path`'s header and records the file; returns where its tensors lie.
    fn add_file(&mut self, path: &Path) -> Result<Vec<(String, TensorLocation)>> {
        let mut file = File::open(path).map_err(io_error(path))?;
        let file_len = file.metadata().map_err(io_error(path))?.len();
        let mut len_bytes = [0u8; 8];
        file.read_exact(&mut len_bytes).map_err(|_| {
            bad(
                path,
                "not a safetensors file: shorter than its header".into(),
            )
        })?;
        let header_len = u64::from_le_bytes(len_bytes);
        if header_len > MAX_HEADER_BYTES || 8 + header_len > file_len {
            return Err(bad(
                path,
                format!(
                    "not a safetensors file: a header of {header_len} bytes in a file of {file_len}"
                ),
            ));
        }
        let mut header = vec![0u8; header_len as usize];
        file.read_exact(&mut header).map_err(io_error(path))?;
        // Deserialising the metadata checks that the tensors tile the data without gaps
        // or overlaps and that every byte range fits its dtype and shape.
        let metadata: Metadata = serde_json::from_slice(&header)
            .map_err(|e| bad(path, format!("not a safetensors file: {e}")))?;
        let data_start = 8 + header_len;
        if data_start + metadata.data_len() as u64 != file_len {
            return Err(bad(
                path,
                format!(
                    "the header describes {} bytes of tensor data, the file holds {} (truncated or padded)",
                    metadata.data_len(),
                    file_len - data_start
                ),
            ));
        }
        if let Some(strings) = metadata.metadata() {
            self.header_metadata.extend(strings.clone());
        }
        let index = self.files.len();
        let mut locations = Vec::new();
        for (name, info) in metadata.tensors() {
            let (start, end) = info.data_offsets;
            locations.push((
                name,
                TensorLocation {
                    file: index,
                    dtype: info.dtype,
                    shape: info.shape.clone(),
                    start: data_start + start as u64,
                    len: end - start,
                },
            ));
        }
        self.files.push((path.to_path_buf(), file));
        Ok(locations)
    }

    /// The strings of the headers' `__metadata__` (what a writer recorded besides tensors).
    pub fn header_metadata(&self) -> &HashMap<String, String> {
        &self.header_metadata
    }

    /// What was opened: the folder's file or its index.
    pub fn path(&self) -> &Path {
        &self.root
    }

    /// The tensor names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.tensors.keys().map(String::as_str)
    }

    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|t| t.shape.as_slice())
    }

    /// The dtype a tensor is stored in (reads convert f16 and bf16 to f32).
    pub fn stored_dtype(&self, name: &str) -> Option<Dtype> {
        self.tensors.get(name).map(|t| t.dtype)
    }

    /// Reads the tensor `name` from its file, as f32 (from f32, f16 or bf16; other dtypes
    /// are an error). `None` when there is no such tensor.
    pub fn read_f32(&self, name: &str) -> Option<Result<TensorData>> {
        let location = self.tensors.get(name)?;
        let (path, file) = &self.files[location.file];
        let dtype = match location.dtype {
            Dtype::F32 => DType::F32,
            Dtype::F16 => DType::F16,
            Dtype::BF16 => DType::BF16,
            other => {
                return Some(Err(bad(
                    path,
                    format!("tensor `{name}` has dtype {other:?}; only f32, f16 and bf16 are read"),
                )));
            }
        };
        let elements = location.shape.iter().product::<usize>();
        let mut values: Vec<f32> = Vec::with_capacity(elements);
        // Through one small reused buffer, converted piece by piece into the f32 values:
        // the only large allocation is the tensor itself (a whole-tensor read buffer and
        // Burn's conversion each cost a fresh, kernel-zeroed allocation: most of a 3B
        // load's time went to page faults before).
        let mut chunk = self.chunk.borrow_mut();
        let wanted = CHUNK_BYTES.min(location.len);
        if chunk.len() < wanted {
            chunk.resize(wanted, 0);
        }
        let read = (|| -> std::io::Result<()> {
            let mut file = file;
            file.seek(SeekFrom::Start(location.start))?;
            let mut left = location.len;
            while left > 0 {
                let n = left.min(chunk.len());
                file.read_exact(&mut chunk[..n])?;
                append_as_f32(&chunk[..n], dtype, &mut values);
                left -= n;
            }
            Ok(())
        })();
        Some(
            read.map_err(io_error(path))
                .map(|()| TensorData::new(values, location.shape.clone())),
        )
    }
}

/// Bytes read per piece (a multiple of every element size).
const CHUNK_BYTES: usize = 1 << 24;

/// Appends the little-endian elements of `bytes` (f32, f16 or bf16) to `out` as f32.
fn append_as_f32(bytes: &[u8], dtype: DType, out: &mut Vec<f32>) {
    match dtype {
        DType::F32 => out.extend(
            bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        ),
        // bf16 is the top half of an f32: exact.
        DType::BF16 => out.extend(
            bytes
                .chunks_exact(2)
                .map(|b| f32::from_bits(u32::from(u16::from_le_bytes([b[0], b[1]])) << 16)),
        ),
        DType::F16 => out.extend(
            bytes
                .chunks_exact(2)
                .map(|b| burn::tensor::f16::from_le_bytes([b[0], b[1]]).to_f32()),
        ),
        other => unreachable!("read_f32 passes f32, f16 and bf16 only, not {other:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::tensor::TensorView;

    /// A folder of its own under the temp dir, removed when dropped.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir()
                .join(format!("vlia-safetensors-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            Scratch(dir)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Writes `tensors` (name, dtype, shape, little-endian bytes) as one safetensors file.
    fn write_shard(path: &Path, tensors: &[(&str, Dtype, Vec<usize>, Vec<u8>)]) {
        let views: Vec<(String, TensorView)> = tensors
            .iter()
            .map(|(name, dtype, shape, bytes)| {
                (
                    name.to_string(),
                    TensorView::new(*dtype, shape.clone(), bytes).unwrap(),
                )
            })
            .collect();
        safetensors::serialize_to_file(views, None, path).unwrap();
    }

    fn f32_bytes(values: &[f32]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn write_index(dir: &Path, map: &[(&str, &str)]) {
        let weight_map: BTreeMap<&str, &str> = map.iter().copied().collect();
        let index = serde_json::json!({"metadata": {"total_size": 0}, "weight_map": weight_map});
        std::fs::write(dir.join(INDEX_FILE), index.to_string()).unwrap();
    }

    /// Two shards: `a` (f32) in the first, `b` (bf16) and `c` (f16) in the second.
    fn two_shards(dir: &Path) {
        write_shard(
            &dir.join("model-00001-of-00002.safetensors"),
            &[(
                "a",
                Dtype::F32,
                vec![2, 2],
                f32_bytes(&[1.0, -2.0, 3.5, 0.25]),
            )],
        );
        let bf16: Vec<u8> = [1.5f32, -0.375, 1e4]
            .iter()
            .flat_map(|v| burn::tensor::bf16::from_f32(*v).to_le_bytes())
            .collect();
        let f16: Vec<u8> = [0.5f32, -6.0]
            .iter()
            .flat_map(|v| burn::tensor::f16::from_f32(*v).to_le_bytes())
            .collect();
        write_shard(
            &dir.join("model-00002-of-00002.safetensors"),
            &[
                ("b", Dtype::BF16, vec![3], bf16),
                ("c", Dtype::F16, vec![1, 2], f16),
            ],
        );
        write_index(
            dir,
            &[
                ("a", "model-00001-of-00002.safetensors"),
                ("b", "model-00002-of-00002.safetensors"),
                ("c", "model-00002-of-00002.safetensors"),
            ],
        );
    }

    fn values(checkpoint: &SafetensorsCheckpoint, name: &str) -> Vec<f32> {
        checkpoint
            .read_f32(name)
            .unwrap()
            .unwrap()
            .try_to_vec::<f32>()
            .unwrap()
    }

    #[test]
    fn shards_read_tensor_by_tensor_as_f32() {
        let scratch = Scratch::new("shards");
        two_shards(&scratch.0);
        let checkpoint = SafetensorsCheckpoint::open_dir(&scratch.0).unwrap();
        assert_eq!(checkpoint.names().collect::<Vec<_>>(), ["a", "b", "c"]);
        assert_eq!(checkpoint.shape("a"), Some(&[2, 2][..]));
        assert_eq!(checkpoint.stored_dtype("b"), Some(Dtype::BF16));
        assert_eq!(values(&checkpoint, "a"), [1.0, -2.0, 3.5, 0.25]);
        // bf16 keeps 8 significant bits: 1e4 comes back rounded.
        assert_eq!(
            values(&checkpoint, "b"),
            [1.5, -0.375, burn::tensor::bf16::from_f32(1e4).to_f32()]
        );
        assert_eq!(values(&checkpoint, "c"), [0.5, -6.0]);
        assert!(checkpoint.read_f32("d").is_none());
    }

    #[test]
    fn a_folder_without_an_index_reads_its_single_file() {
        let scratch = Scratch::new("single");
        write_shard(
            &scratch.0.join(SINGLE_FILE),
            &[("w", Dtype::F32, vec![1], f32_bytes(&[7.0]))],
        );
        let checkpoint = SafetensorsCheckpoint::open_dir(&scratch.0).unwrap();
        assert_eq!(values(&checkpoint, "w"), [7.0]);
        std::fs::remove_file(scratch.0.join(SINGLE_FILE)).unwrap();
        let err = SafetensorsCheckpoint::open_dir(&scratch.0).unwrap_err();
        assert!(
            err.to_string()
                .contains("neither model.safetensors nor model.safetensors.index.json"),
            "{err}"
        );
    }

    fn open_error(dir: &Path) -> String {
        SafetensorsCheckpoint::open_dir(dir)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn an_index_that_disagrees_with_its_shards_is_refused_with_the_tensor_named() {
        let scratch = Scratch::new("index");
        let dir = &scratch.0;
        two_shards(dir);
        // A tensor put in the wrong shard.
        write_index(
            dir,
            &[
                ("a", "model-00002-of-00002.safetensors"),
                ("b", "model-00002-of-00002.safetensors"),
                ("c", "model-00002-of-00002.safetensors"),
            ],
        );
        let err = open_error(dir);
        assert!(
            err.contains(
                "the index puts `a` in model-00002-of-00002.safetensors, which does not hold it"
            ),
            "{err}"
        );
        // A shard's tensor the index leaves out.
        write_index(
            dir,
            &[
                ("a", "model-00001-of-00002.safetensors"),
                ("b", "model-00002-of-00002.safetensors"),
            ],
        );
        let err = open_error(dir);
        assert!(
            err.contains("model-00002-of-00002.safetensors: this shard holds `c`, which the index does not list"),
            "{err}"
        );
        // A shard that is not there.
        write_index(dir, &[("a", "model-00009-of-00009.safetensors")]);
        let err = open_error(dir);
        assert!(err.contains("model-00009-of-00009.safetensors"), "{err}");
        // A shard outside the folder is not followed.
        for outside in [
            "../model.safetensors",
            "/etc/passwd",
            "",
            "sub/x.safetensors",
        ] {
            write_index(dir, &[("a", outside)]);
            let err = open_error(dir);
            assert!(
                err.contains("which is not a file name in this folder"),
                "{outside}: {err}"
            );
        }
        // Not an index at all.
        std::fs::write(dir.join(INDEX_FILE), "{\"weights\": 1}").unwrap();
        let err = open_error(dir);
        assert!(err.contains("not a safetensors index"), "{err}");
    }

    #[test]
    fn truncated_padded_and_foreign_files_are_refused() {
        let scratch = Scratch::new("truncated");
        let path = scratch.0.join(SINGLE_FILE);
        write_shard(&path, &[("w", Dtype::F32, vec![4], f32_bytes(&[1.0; 4]))]);
        let whole = std::fs::read(&path).unwrap();
        std::fs::write(&path, &whole[..whole.len() - 3]).unwrap();
        let err = SafetensorsCheckpoint::open_file(&path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("16 bytes of tensor data, the file holds 13"),
            "{err}"
        );
        let mut padded = whole.clone();
        padded.push(0);
        std::fs::write(&path, &padded).unwrap();
        let err = SafetensorsCheckpoint::open_file(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("truncated or padded"), "{err}");
        std::fs::write(&path, b"PK\x03\x04 a zip file, not safetensors").unwrap();
        let err = SafetensorsCheckpoint::open_file(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("not a safetensors file"), "{err}");
        std::fs::write(&path, [1u8, 2]).unwrap();
        let err = SafetensorsCheckpoint::open_file(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("shorter than its header"), "{err}");
        write_shard(
            &path,
            &[("ids", Dtype::I64, vec![1], 5i64.to_le_bytes().to_vec())],
        );
        // Any header opens; a dtype other than f32, f16 and bf16 is refused when read.
        let checkpoint = SafetensorsCheckpoint::open_file(&path).unwrap();
        assert_eq!(checkpoint.stored_dtype("ids"), Some(Dtype::I64));
        let err = checkpoint.read_f32("ids").unwrap().unwrap_err().to_string();
        assert!(
            err.contains("tensor `ids` has dtype I64; only f32, f16 and bf16 are read"),
            "{err}"
        );
    }
}
