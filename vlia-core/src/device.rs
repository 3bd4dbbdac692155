//! Choosing the Burn device a run computes on. The same model code runs on each: Burn
//! 0.22 dispatches on a runtime `Device`, so only this choice differs between CPU and GPU.

use std::str::FromStr;

use burn::tensor::Device;

use crate::error::{CoreError, Result};

/// A compute device by name, as in configs and on the command line.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceChoice {
    /// Burn's pure-Rust CPU backend (always built).
    #[default]
    Flex,
    /// Burn's ndarray CPU backend (cargo feature `ndarray`; deprecated upstream).
    Ndarray,
    /// The default wgpu adapter (cargo feature `wgpu`): a GPU where there is one.
    Wgpu,
    /// The first CUDA GPU (cargo feature `cuda`); several with `[train.distributed]
    /// engine = "burn"`.
    Cuda,
}

impl DeviceChoice {
    pub const ALL: [DeviceChoice; 4] = [
        DeviceChoice::Flex,
        DeviceChoice::Ndarray,
        DeviceChoice::Wgpu,
        DeviceChoice::Cuda,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            DeviceChoice::Flex => "flex",
            DeviceChoice::Ndarray => "ndarray",
            DeviceChoice::Wgpu => "wgpu",
            DeviceChoice::Cuda => "cuda",
        }
    }

    /// Whether this binary was built with the backend.
    pub fn is_available(self) -> bool {
        match self {
            DeviceChoice::Flex => true,
            DeviceChoice::Ndarray => cfg!(feature = "ndarray"),
            DeviceChoice::Wgpu => cfg!(feature = "wgpu"),
            DeviceChoice::Cuda => cfg!(feature = "cuda"),
        }
    }

    /// The device for inference; call `.autodiff()` on it for training.
    pub fn device(self) -> Result<Device> {
        if !self.is_available() {
            return Err(CoreError::invalid(format!(
                "this build has no `{0}` backend: rebuild with `--features {0}`",
                self.as_str()
            )));
        }
        Ok(match self {
            DeviceChoice::Flex => Device::flex(),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)] // still offered so results can be compared against it
            DeviceChoice::Ndarray => Device::ndarray(),
            #[cfg(feature = "wgpu")]
            DeviceChoice::Wgpu => Device::wgpu(burn::tensor::DeviceKind::DefaultDevice),
            #[cfg(feature = "cuda")]
            DeviceChoice::Cuda => Device::cuda(0usize),
            #[allow(unreachable_patterns)] // only reachable for backends not compiled in
            _ => unreachable!("availability was checked above"),
        })
    }
}

/// The CUDA devices of the given indices (none: every CUDA device the driver reports),
/// for data parallelism across the GPUs of one machine.
pub fn cuda_devices(indices: &[usize]) -> Result<Vec<Device>> {
    if !DeviceChoice::Cuda.is_available() {
        return Err(CoreError::invalid(
            "this build has no `cuda` backend: rebuild with `--features cuda`",
        ));
    }
    #[cfg(feature = "cuda")]
    {
        let count = Device::enumerate(burn::tensor::DeviceType::Cuda).len();
        let indices: Vec<usize> = if indices.is_empty() {
            (0..count).collect()
        } else {
            indices.to_vec()
        };
        if let Some(missing) = indices.iter().find(|&&i| i >= count) {
            return Err(CoreError::invalid(format!(
                "CUDA device {missing} does not exist: this machine has {count} (0..{count})"
            )));
        }
        let mut seen = indices.clone();
        seen.sort_unstable();
        seen.dedup();
        if seen.len() != indices.len() {
            return Err(CoreError::invalid(format!(
                "CUDA devices {indices:?} name a device twice: list each once"
            )));
        }
        Ok(indices.into_iter().map(Device::cuda).collect())
    }
    #[cfg(not(feature = "cuda"))]
    unreachable!("availability was checked above: {indices:?}")
}

impl FromStr for DeviceChoice {
    type Err = CoreError;

    fn from_str(s: &str) -> Result<Self> {
        DeviceChoice::ALL
            .into_iter()
            .find(|d| d.as_str() == s)
            .ok_or_else(|| {
                CoreError::invalid(format!(
                    "unknown device `{s}`: use flex, ndarray, wgpu or cuda"
                ))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Tensor;

    #[test]
    fn flex_computes_and_missing_backends_say_how_to_get_them() {
        let device = DeviceChoice::Flex.device().unwrap();
        let t = Tensor::<1>::from_floats([1.0, 2.0, 3.0], &device);
        assert_eq!(t.sum().into_scalar::<f32>(), 6.0);
        for choice in DeviceChoice::ALL.into_iter().filter(|d| !d.is_available()) {
            let err = choice.device().unwrap_err().to_string();
            assert!(
                err.contains(&format!("--features {}", choice.as_str())),
                "{err}"
            );
        }
        assert_eq!("wgpu".parse::<DeviceChoice>().unwrap(), DeviceChoice::Wgpu);
        assert_eq!("cuda".parse::<DeviceChoice>().unwrap(), DeviceChoice::Cuda);
        assert!("metal".parse::<DeviceChoice>().is_err());
    }
}
