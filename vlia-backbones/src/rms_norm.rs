//! Gemma's RMSNorm: `x / rms(x) * (1 + w)`. Burn's `nn::RmsNorm` multiplies by `w`
//! alone, so checkpoints (whose `w` is stored as an offset from 1) need this one.

use burn::module::Param;
use burn::prelude::*;

use crate::fused::rms::rms_normalize;

/// Configuration of [`GemmaRmsNorm`].
#[derive(Config, Debug)]
pub struct GemmaRmsNormConfig {
    /// Size of the normalised (last) dimension.
    pub d_model: usize,
    /// Added to the mean square for stability.
    #[config(default = 1e-6)]
    pub epsilon: f64,
}

impl GemmaRmsNormConfig {
    /// A norm with `w = 0`, i.e. a plain RMS normalisation.
    pub fn init(&self, device: &Device) -> GemmaRmsNorm {
        GemmaRmsNorm {
            weight: Param::from_tensor(Tensor::zeros([self.d_model], device)),
            epsilon: self.epsilon,
        }
    }
}

/// RMS normalisation scaled by `1 + weight`.
#[derive(Module, Debug)]
pub struct GemmaRmsNorm {
    /// Offset of the scale from 1, `[d_model]`.
    pub weight: Param<Tensor<1>>,
    pub epsilon: f64,
}

impl GemmaRmsNorm {
    /// # Shapes
    /// - input: `[..., d_model]`
    /// - output: same as input
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let scale = self.weight.val().add_scalar(1.0);
        let mut shape = [1usize; D];
        shape[D - 1] = scale.dims()[0];
        rms_normalize(x, self.epsilon).mul(scale.reshape(shape))
    }
}
