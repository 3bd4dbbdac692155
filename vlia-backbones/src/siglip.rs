//! A SigLIP-style vision tower: a patch-embedding convolution, a learned position
//! embedding, pre-LayerNorm transformer blocks with a tanh-GELU MLP, and a final
//! LayerNorm. Reads like HF `modeling_siglip.py`.

use crate::fused::gelu::gelu_tanh;
use burn::module::Param;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::attention::{attend, merge_heads, split_heads};
use crate::fused::layer_norm::layer_norm;
use crate::fused::linear::linear;
use crate::fused::matmul::scaled_matmul;

/// Sizes of a SigLIP vision tower.
#[derive(Config, Debug, PartialEq)]
pub struct SiglipConfig {
    /// Square input side, pixels.
    pub image_size: usize,
    /// Square patch side, pixels.
    pub patch_size: usize,
    pub width: usize,
    pub depth: usize,
    pub mlp_dim: usize,
    pub num_heads: usize,
    #[config(default = 1e-6)]
    pub layer_norm_eps: f64,
}

impl SiglipConfig {
    /// Patches (= image tokens) per image.
    pub fn num_patches(&self) -> usize {
        (self.image_size / self.patch_size).pow(2)
    }

    pub fn init(&self, device: &Device) -> Siglip {
        let norm = LayerNormConfig::new(self.width).with_epsilon(self.layer_norm_eps);
        let linear = |i, o| LinearConfig::new(i, o).init(device);
        Siglip {
            patch_embedding: Conv2dConfig::new([3, self.width], [self.patch_size, self.patch_size])
                .with_stride([self.patch_size, self.patch_size])
                .init(device),
            position_embedding: Param::from_tensor(Tensor::random(
                [self.num_patches(), self.width],
                burn::tensor::Distribution::Normal(0.0, 0.02),
                device,
            )),
            layers: (0..self.depth)
                .map(|_| SiglipLayer {
                    layer_norm1: norm.init(device),
                    q_proj: linear(self.width, self.width),
                    k_proj: linear(self.width, self.width),
                    v_proj: linear(self.width, self.width),
                    out_proj: linear(self.width, self.width),
                    layer_norm2: norm.init(device),
                    fc1: linear(self.width, self.mlp_dim),
                    fc2: linear(self.mlp_dim, self.width),
                    num_heads: self.num_heads,
                    layer_norm_eps: self.layer_norm_eps,
                })
                .collect(),
            post_layernorm: norm.init(device),
            layer_norm_eps: self.layer_norm_eps,
        }
    }
}

/// One pre-norm encoder block.
#[derive(Module, Debug)]
pub struct SiglipLayer {
    pub layer_norm1: LayerNorm,
    pub q_proj: Linear,
    pub k_proj: Linear,
    pub v_proj: Linear,
    pub out_proj: Linear,
    pub layer_norm2: LayerNorm,
    pub fc1: Linear,
    pub fc2: Linear,
    pub num_heads: usize,
    /// The norms' epsilon (Burn's `LayerNorm` keeps its own private).
    pub layer_norm_eps: f64,
}

impl SiglipLayer {
    /// # Shapes
    /// - x: `[batch, patches, width]` -> same
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let width = x.dims()[2];
        let head_dim = width / self.num_heads;
        let eps = self.layer_norm_eps;
        let h = layer_norm(&self.layer_norm1, eps, x.clone());
        let q = split_heads(linear(&self.q_proj, h.clone()), self.num_heads, head_dim);
        let k = split_heads(linear(&self.k_proj, h.clone()), self.num_heads, head_dim);
        let v = split_heads(linear(&self.v_proj, h), self.num_heads, head_dim);
        let x = x + linear(&self.out_proj, merge_heads(attend(q, k, v, None)));
        let h = linear(
            &self.fc2,
            gelu_tanh(linear(
                &self.fc1,
                layer_norm(&self.layer_norm2, eps, x.clone()),
            )),
        );
        x + h
    }
}

/// The vision tower.
#[derive(Module, Debug)]
pub struct Siglip {
    pub patch_embedding: Conv2d,
    /// `[patches, width]`.
    pub position_embedding: Param<Tensor<2>>,
    pub layers: Vec<SiglipLayer>,
    pub post_layernorm: LayerNorm,
    /// The norms' epsilon (Burn's `LayerNorm` keeps its own private).
    pub layer_norm_eps: f64,
}

impl Siglip {
    /// The square side, in pixels, of the images this tower was built for (patch side
    /// times patches per side, read off the weights).
    pub fn image_side(&self) -> usize {
        let patch = self.patch_embedding.weight.val().dims()[2];
        let patches = self.position_embedding.val().dims()[0];
        patch * patches.isqrt()
    }

    /// Checks `pixels` before they reach the convolution: a non-empty batch of 3-channel
    /// images of exactly [`Self::image_side`] (anything else would crash the GEMM or drop
    /// a border silently) with finite values.
    pub fn check_pixels(&self, pixels: &Tensor<4>) -> crate::error::Result<()> {
        let [b, c, h, w] = pixels.dims();
        let side = self.image_side();
        let problem = if b == 0 {
            Some("the batch is empty".to_string())
        } else if c != 3 {
            Some(format!("{c} channels, the vision tower reads 3 (RGB)"))
        } else if (h, w) != (side, side) {
            Some(format!(
                "images of {h}x{w} pixels, the vision tower reads {side}x{side}: resize them"
            ))
        } else {
            None
        };
        if let Some(problem) = problem {
            return Err(crate::error::BackboneError::Invalid(format!(
                "pixel_values of shape [{b}, {c}, {h}, {w}]: {problem}"
            )));
        }
        let finite = pixels.clone().is_finite().all().into_scalar::<bool>();
        if !finite {
            return Err(crate::error::BackboneError::Invalid(
                "pixel_values hold NaN or infinite values".into(),
            ));
        }
        // SigLIP reads (x / 255 - 0.5) / 0.5; 0-255 pixels would run and give other
        // logits without a word.
        let largest = pixels.clone().abs().max().into_scalar::<f32>();
        if largest > 1.0 + 1e-4 {
            return Err(crate::error::BackboneError::Invalid(format!(
                "pixel_values reach {largest}; SigLIP takes pixels scaled to [-1, 1] ((x / 255 - 0.5) / 0.5)"
            )));
        }
        Ok(())
    }

    /// The patch-embedding convolution, whose stride is its kernel, as what it is: each
    /// non-overlapping `p x p` patch (channel-major, as the kernel is laid out) times the
    /// kernel seen as a `[3 p p, width]` matrix, through the fused product (flex ran the
    /// convolution as a general 3-D one: 3.6% of a `tiny64` training step, perf, the lab
    /// notebook, 2026-12-18). Images whose side is not a multiple of `p` take the convolution, which drops
    /// the border as before.
    ///
    /// # Shapes
    /// - pixels: `[batch, 3, h, w]` -> `[batch, patches, width]`
    fn embed_patches(&self, pixels: Tensor<4>) -> Tensor<3> {
        let weight = self.patch_embedding.weight.val();
        let [width, channels, p, _] = weight.dims();
        let [b, c, h, w] = pixels.dims();
        if c != channels || h % p != 0 || w % p != 0 {
            return self.convolve_patches(pixels);
        }
        let (ph, pw, depth) = (h / p, w / p, c * p * p);
        let patches = pixels
            .reshape([b, c, ph, p, pw, p])
            .permute([0, 2, 4, 1, 3, 5])
            .reshape([1, b * ph * pw, depth]);
        let kernel = weight.reshape([1, width, depth]).swap_dims(1, 2);
        let x = scaled_matmul(patches, kernel, 1.0).reshape([b, ph * pw, width]);
        match &self.patch_embedding.bias {
            Some(bias) => x + bias.val().reshape([1, 1, width]),
            None => x,
        }
    }

    /// The patch embedding by Burn's convolution (same shapes as [`Self::embed_patches`]).
    fn convolve_patches(&self, pixels: Tensor<4>) -> Tensor<3> {
        let patches = self.patch_embedding.forward(pixels); // [b, width, h', w']
        let [b, width, ph, pw] = patches.dims();
        patches.reshape([b, width, ph * pw]).swap_dims(1, 2)
    }

    /// # Shapes
    /// - pixels: `[batch, 3, image_size, image_size]` in [-1, 1]
    /// - output: `[batch, patches, width]`
    pub fn forward(&self, pixels: Tensor<4>) -> Tensor<3> {
        let mut x = self.embed_patches(pixels) + self.position_embedding.val().unsqueeze_dim(0);
        for layer in &self.layers {
            x = layer.forward(x);
        }
        layer_norm(&self.post_layernorm, self.layer_norm_eps, x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::max_abs_difference;
    use burn::tensor::Distribution;

    /// The patches-times-kernel product against Burn's convolution: output, and the
    /// gradients of the pixels, the kernel and the bias.
    #[test]
    fn patch_embedding_matches_the_convolution() {
        let device = Device::flex().autodiff();
        let tower = SiglipConfig::new(16, 4, 12, 1, 24, 2).init(&device);
        let pixels = Tensor::<4>::random([2, 3, 16, 16], Distribution::Uniform(-1.0, 1.0), &device);
        let w = Tensor::<3>::random([2, 16, 12], Distribution::Normal(0.0, 1.0), &device);
        let run = |f: &dyn Fn(Tensor<4>) -> Tensor<3>| {
            let pixels = pixels.clone().require_grad();
            let y = f(pixels.clone());
            let grads = (y.clone() * w.clone()).sum().backward();
            let conv = &tower.patch_embedding;
            let flat = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap();
            [
                y.into_data().try_to_vec::<f32>().unwrap(),
                flat(pixels.grad(&grads).unwrap()),
                flat(conv.weight.val().grad(&grads).unwrap()),
                conv.bias
                    .as_ref()
                    .unwrap()
                    .val()
                    .grad(&grads)
                    .unwrap()
                    .into_data()
                    .try_to_vec::<f32>()
                    .unwrap(),
            ]
        };
        let ours = run(&|p| tower.embed_patches(p));
        let convolution = run(&|p| tower.convolve_patches(p));
        for (name, (a, b)) in ["y", "d pixels", "d kernel", "d bias"]
            .iter()
            .zip(ours.iter().zip(&convolution))
        {
            let error = max_abs_difference(a, b);
            println!("{name}: max |difference| {error:e}");
            assert!(error < 1e-5, "{name} differs by {error}");
        }
    }
}
