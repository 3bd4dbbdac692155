//! Summing a step's gradients over the ranks of a data-parallel job: every rank visits
//! the model's parameters in the same order, agrees first on which parameters have a
//! gradient on any rank (a frozen or unreached part has none, and AdamW must not step it),
//! then adds those gradients flattened into one vector, in all-reduces of at most
//! `bucket_len` values, and puts the sums back in place.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::TensorData;

use crate::distributed::Collective;

/// Visits every float parameter: whether this rank has its gradient, and its size.
struct Presence<'a> {
    grads: &'a GradientsParams,
    present: Vec<u32>,
    lengths: Vec<usize>,
}

impl ModuleVisitor for Presence<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.present
            .push(u32::from(self.grads.get::<D>(param.id).is_some()));
        self.lengths.push(param.val().shape().num_elements());
    }
}

/// Appends the gradient of each parameter some rank has (zeros where this rank has none).
struct Flatten<'a> {
    grads: &'a mut GradientsParams,
    anywhere: &'a [bool],
    index: usize,
    values: Vec<f32>,
}

impl ModuleVisitor for Flatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let index = self.index;
        self.index += 1;
        if !self.anywhere[index] {
            return;
        }
        match self.grads.remove::<D>(param.id) {
            Some(g) => {
                let data = g.into_data().convert::<f32>();
                let slice = data
                    .as_slice::<f32>()
                    .expect("a gradient converted to f32 reads as f32");
                self.values.extend_from_slice(slice);
            }
            None => {
                let len = param.val().shape().num_elements();
                self.values.resize(self.values.len() + len, 0.0);
            }
        }
    }
}

/// Registers the summed gradients back under their parameters' ids.
struct Unflatten<'a> {
    grads: &'a mut GradientsParams,
    anywhere: &'a [bool],
    index: usize,
    values: &'a [f32],
    offset: usize,
}

impl ModuleVisitor for Unflatten<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let index = self.index;
        self.index += 1;
        if !self.anywhere[index] {
            return;
        }
        let value = param.val();
        let shape = value.shape();
        let len = shape.num_elements();
        let sums = self.values[self.offset..self.offset + len].to_vec();
        self.offset += len;
        // Gradients live on the inner (non-autodiff) backend of the parameter's device.
        let device = value.inner().device();
        let grad = Tensor::<D>::from_data(TensorData::new(sums, shape), &device);
        self.grads.register(param.id, grad);
    }
}

/// Replaces `grads` (this rank's gradients of `module`) with their sum over the ranks of
/// `collective`. Every rank must call it with the same model at the same step.
pub fn all_reduce_gradients<M: Module>(
    module: &M,
    grads: &mut GradientsParams,
    collective: &dyn Collective,
    bucket_len: usize,
) {
    let mut presence = Presence {
        grads,
        present: Vec::new(),
        lengths: Vec::new(),
    };
    module.visit(&mut presence);
    let Presence { mut present, .. } = presence;
    collective.sum_u32(&mut present);
    let anywhere: Vec<bool> = present.iter().map(|&n| n > 0).collect();

    let mut flatten = Flatten {
        grads,
        anywhere: &anywhere,
        index: 0,
        values: Vec::new(),
    };
    module.visit(&mut flatten);
    let mut values = flatten.values;
    for bucket in values.chunks_mut(bucket_len.max(1)) {
        collective.sum_f32(bucket);
    }
    let mut unflatten = Unflatten {
        grads,
        anywhere: &anywhere,
        index: 0,
        values: &values,
        offset: 0,
    };
    module.visit(&mut unflatten);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Barrier, Mutex};

    use burn::nn::{Linear, LinearConfig};
    use vlia_core::grad_sum::add_gradients;

    /// Ranks as threads of one test: each sum adds every rank's vector through shared
    /// slots, in rank order.
    struct ThreadRanks {
        rank: usize,
        size: usize,
        slots: Arc<Mutex<Vec<Vec<f64>>>>,
        barrier: Arc<Barrier>,
    }

    impl ThreadRanks {
        fn sum(&self, values: Vec<f64>) -> Vec<f64> {
            self.slots.lock().unwrap()[self.rank] = values;
            self.barrier.wait();
            let slots = self.slots.lock().unwrap().clone();
            self.barrier.wait();
            let mut total = vec![0.0; slots[0].len()];
            for slot in &slots {
                for (t, v) in total.iter_mut().zip(slot) {
                    *t += v;
                }
            }
            total
        }
    }

    impl Collective for ThreadRanks {
        fn rank(&self) -> usize {
            self.rank
        }
        fn size(&self) -> usize {
            self.size
        }
        fn sum_f32(&self, values: &mut [f32]) {
            let sums = self.sum(values.iter().map(|&v| f64::from(v)).collect());
            for (v, s) in values.iter_mut().zip(sums) {
                *v = s as f32;
            }
        }
        fn sum_u32(&self, values: &mut [u32]) {
            let sums = self.sum(values.iter().map(|&v| f64::from(v)).collect());
            for (v, s) in values.iter_mut().zip(sums) {
                *v = s as u32;
            }
        }
        fn gather_u64(&self, _value: u64) -> Vec<u64> {
            unimplemented!("not used here")
        }
        fn abort(&self, code: i32) -> ! {
            panic!("abort({code})")
        }
    }

    /// Two ranks' gradients summed through buckets of 5 values (the weight's 6 values
    /// straddle two buckets) equal the two added in memory; a parameter with a gradient
    /// on one rank only gets that gradient on both; none anywhere stays none.
    #[test]
    fn all_reduce_equals_the_sum_in_memory() {
        let device = Device::flex().autodiff();
        let model: Linear = LinearConfig::new(3, 2).init(&device);
        let x = Tensor::<2>::random([6, 3], burn::tensor::Distribution::Default, &device);
        let grads_of = |rows: std::ops::Range<usize>, with_bias: bool| {
            let m = model.clone().fork(&device);
            let y = m.forward(x.clone().slice([rows, 0..3]));
            let loss = y.powf_scalar(2.0).sum();
            let mut grads = GradientsParams::from_grads(loss.backward(), &m);
            if !with_bias {
                grads.remove::<1>(m.bias.as_ref().unwrap().id);
            }
            grads
        };
        let mut expected = grads_of(0..4, false);
        add_gradients(&model, &mut expected, grads_of(4..6, true));

        let slots = Arc::new(Mutex::new(vec![Vec::new(); 2]));
        let barrier = Arc::new(Barrier::new(2));
        let reduced: Vec<(Vec<f32>, Option<Vec<f32>>)> = std::thread::scope(|scope| {
            let handles: Vec<_> = [(0..4, false), (4..6, true)]
                .into_iter()
                .enumerate()
                .map(|(rank, (rows, with_bias))| {
                    let ranks = ThreadRanks {
                        rank,
                        size: 2,
                        slots: slots.clone(),
                        barrier: barrier.clone(),
                    };
                    let mut grads = grads_of(rows, with_bias);
                    let model = &model;
                    scope.spawn(move || {
                        all_reduce_gradients(model, &mut grads, &ranks, 5);
                        let weight = grads.get::<2>(model.weight.id).unwrap();
                        let bias = grads.get::<1>(model.bias.as_ref().unwrap().id);
                        let values = |d: TensorData| d.as_slice::<f32>().unwrap().to_vec();
                        (
                            values(weight.into_data()),
                            bias.map(|b| values(b.into_data())),
                        )
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let want_weight = expected.get::<2>(model.weight.id).unwrap().into_data();
        let want_bias = expected
            .get::<1>(model.bias.as_ref().unwrap().id)
            .unwrap()
            .into_data();
        for (weight, bias) in reduced {
            assert_eq!(weight, want_weight.as_slice::<f32>().unwrap());
            assert_eq!(bias.unwrap(), want_bias.as_slice::<f32>().unwrap());
        }
    }
}
