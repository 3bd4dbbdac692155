//! An exponential moving average of the weights, kept as a second (inference) copy of the
//! model: after every optimiser step, `ema = decay * ema + (1 - decay) * weights`.

use std::collections::VecDeque;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::Tensor;
use vlia_heads::vlia::Vlia;

/// Collects every float parameter, flattened, in visit order.
struct Flatten {
    values: VecDeque<Tensor<1>>,
}

impl ModuleVisitor for Flatten {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let value = param.val();
        let n = value.shape().num_elements();
        self.values.push_back(value.reshape([n]));
    }
}

/// Blends each parameter with the next collected value.
struct Blend {
    current: VecDeque<Tensor<1>>,
    decay: f64,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let current = self
            .current
            .pop_front()
            .expect("the EMA copy and the model have the same parameters");
        let decay = self.decay;
        param.map(|ema| {
            let shape = ema.shape();
            ema * decay + current.reshape(shape) * (1.0 - decay)
        })
    }
}

/// One EMA update of `ema` towards `model`'s current weights (`model` may be the training
/// copy: its values are read without gradients).
pub fn update(ema: Vlia, model: &Vlia, decay: f64) -> Vlia {
    let mut flatten = Flatten {
        values: VecDeque::new(),
    };
    model.valid().visit(&mut flatten);
    ema.map(&mut Blend {
        current: flatten.values,
        decay,
    })
}
