//! Adding gradients of the same model computed on different data (data-parallel shards).
//! Each shard's model is a fork of one model, so its parameters keep their ids and the
//! gradients can be matched by id.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

struct Add<'a> {
    into: &'a mut GradientsParams,
    other: &'a mut GradientsParams,
}

impl ModuleVisitor for Add<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let sum = match (
            self.into.remove::<D>(param.id),
            self.other.remove::<D>(param.id),
        ) {
            (Some(a), Some(b)) => a + b,
            (Some(g), None) | (None, Some(g)) => g,
            (None, None) => return,
        };
        self.into.register(param.id, sum);
    }
}

/// Adds `other`'s gradients of `module`'s parameters to `into` (a parameter with a
/// gradient in one of them only keeps that one).
pub fn add_gradients<M: Module>(
    module: &M,
    into: &mut GradientsParams,
    mut other: GradientsParams,
) {
    let mut visitor = Add {
        into,
        other: &mut other,
    };
    module.visit(&mut visitor);
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::prelude::*;

    #[test]
    fn gradients_of_two_halves_add_up_to_the_whole_batch() {
        let device = Device::flex().autodiff();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let x = Tensor::<2>::random([6, 3], burn::tensor::Distribution::Default, &device);
        let loss_of = |m: &Linear, rows: std::ops::Range<usize>| {
            m.forward(x.clone().slice([rows, 0..3]))
                .powf_scalar(2.0)
                .sum()
        };
        let whole = GradientsParams::from_grads(loss_of(&model, 0..6).backward(), &model);
        let first = model.clone().fork(&device);
        let second = model.clone().fork(&device);
        let mut sum = GradientsParams::from_grads(loss_of(&first, 0..4).backward(), &first);
        let other = GradientsParams::from_grads(loss_of(&second, 4..6).backward(), &second);
        add_gradients(&model, &mut sum, other);
        let w = model.weight.id;
        let expected = whole.get::<2>(w).unwrap().into_data();
        let got = sum.get::<2>(w).unwrap().into_data();
        expected.assert_approx_eq::<f32>(&got, burn::tensor::Tolerance::absolute(1e-5));
        let b = model.bias.as_ref().unwrap().id;
        let expected = whole.get::<1>(b).unwrap().into_data();
        let got = sum.get::<1>(b).unwrap().into_data();
        expected.assert_approx_eq::<f32>(&got, burn::tensor::Tolerance::absolute(1e-5));
    }
}
