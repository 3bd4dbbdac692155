//! Clipping by the *global* gradient norm: every gradient of a model is scaled by the same
//! factor so that their joint L2 norm is at most `max_norm` (Burn's
//! `GradientClippingConfig::Norm` clips each tensor separately, which changes the
//! direction of the update).

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

struct SquaredNorm<'a> {
    grads: &'a GradientsParams,
    total: f64,
}

impl ModuleVisitor for SquaredNorm<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.total += f64::from(g.powf_scalar(2.0).sum().into_scalar::<f32>());
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    factor: f64,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g * self.factor);
        }
    }
}

/// The global L2 norm of `module`'s gradients in `grads`.
pub fn global_grad_norm<M: Module>(module: &M, grads: &GradientsParams) -> f64 {
    let mut visitor = SquaredNorm { grads, total: 0.0 };
    module.visit(&mut visitor);
    visitor.total.sqrt()
}

/// Scales all gradients so that their global norm is at most `max_norm`; returns the norm
/// before clipping.
pub fn clip_global_norm<M: Module>(module: &M, grads: &mut GradientsParams, max_norm: f64) -> f64 {
    let norm = global_grad_norm(module, grads);
    if norm > max_norm && norm.is_finite() {
        let mut visitor = Scale {
            grads,
            factor: max_norm / norm,
        };
        module.visit(&mut visitor);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::prelude::*;

    #[derive(Module, Debug)]
    struct Two {
        a: Linear,
        b: Linear,
    }

    #[test]
    fn clipping_scales_every_gradient_by_one_factor() {
        let device = Device::flex().autodiff();
        let model = Two {
            a: LinearConfig::new(3, 4).init(&device),
            b: LinearConfig::new(4, 2).init(&device),
        };
        let x = Tensor::<2>::from_floats([[1.0, -2.0, 3.0], [0.5, 0.1, -4.0]], &device);
        let loss = model.b.forward(model.a.forward(x)).powf_scalar(2.0).sum() * 100.0;
        let mut grads = GradientsParams::from_grads(loss.backward(), &model);
        let before_a: Vec<f32> = grads
            .get::<2>(model.a.weight.id)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        let norm = clip_global_norm(&model, &mut grads, 1.0);
        assert!(norm > 1.0);
        assert!((global_grad_norm(&model, &grads) - 1.0).abs() < 1e-4);
        let after_a: Vec<f32> = grads
            .get::<2>(model.a.weight.id)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        for (x, y) in before_a.iter().zip(&after_a) {
            assert!((x / norm as f32 - y).abs() < 1e-5 * x.abs().max(1.0));
        }
        // Below the threshold nothing changes.
        let again = clip_global_norm(&model, &mut grads, 10.0);
        assert!((again - 1.0).abs() < 1e-4);
    }
}
