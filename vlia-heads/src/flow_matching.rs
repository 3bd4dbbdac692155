//! Conditional flow matching for the action expert, in the paper's convention:
//! `a_tau = tau * a + (1 - tau) * eps` with `eps ~ N(0, I)`, `tau ~ U(0, 1)`, target
//! velocity `a - eps`; sampling integrates from noise at `tau = 0` to actions at
//! `tau = 1` with Euler steps. (openpi mirrors time and draws Beta(1.5, 1) times; the
//! convention here is the paper's, the same in training and sampling.)

use burn::prelude::*;

use vlia_core::ActionExpert;

use crate::flow_expert::{ExpertContext, FlowExpert};

impl ActionExpert for FlowExpert {
    type Context = ExpertContext;

    fn horizon(&self) -> usize {
        self.horizon
    }

    fn loss(
        &self,
        context: &ExpertContext,
        state: Tensor<2>,
        actions: Tensor<3>,
        loss_mask: Tensor<3>,
        noise: Tensor<3>,
        time: Tensor<1>,
    ) -> Tensor<1> {
        let b = time.dims()[0];
        let t = time.clone().reshape([b, 1, 1]);
        let noisy = (actions.clone() * t.clone() + noise.clone() * (t.neg() + 1.0))
            * context.action_dims.clone();
        let target = actions - noise;
        let velocity = self.velocity(context, state, noisy, time);
        let weight = loss_mask.clone().sum().clamp_min(1.0);
        ((velocity - target).powf_scalar(2.0) * loss_mask)
            .sum()
            .div(weight)
    }

    fn sample(
        &self,
        context: &ExpertContext,
        state: Tensor<2>,
        noise: Tensor<3>,
        steps: usize,
    ) -> Tensor<3> {
        let b = noise.dims()[0];
        let device = noise.device();
        let steps = steps.max(1);
        let dt = 1.0 / steps as f64;
        let mut x = noise * context.action_dims.clone();
        for i in 0..steps {
            let time = Tensor::<1>::full([b], i as f64 * dt, &device);
            let v = self.velocity(context, state.clone(), x.clone(), time);
            x = (x + v * dt) * context.action_dims.clone();
        }
        x
    }
}
