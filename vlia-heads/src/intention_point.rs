//! The intention as a point for the action expert (`model.intention_point`): the gaze
//! that the chosen intention tokens decode to, as x, y in [-1, 1] of the image. The head's
//! decoding is turned into a table once, so that the point of tokens chosen inside a
//! forward pass (predicted ones included) costs a lookup, not a call into the head.

use burn::prelude::*;
use vlia_core::{ImageSize, IntentionHead};

use crate::error::{HeadsError, Result};

/// Inputs of the intention point: x, y and whether there is one.
pub const INTENTION_POINT_DIM: usize = 3;

/// The intention head's decoding as a table: the point of K tokens is the sum of each
/// token's share, `shares[step * classes + token]` (x, y in [-1, 1] of the image). Empty
/// for a model whose expert takes no point.
#[derive(Clone, Debug, Default)]
pub struct IntentionPoints {
    shares: Vec<[f32; 2]>,
    classes: usize,
}

impl IntentionPoints {
    /// A table of `steps` rows of `classes` shares each (see [`point_shares`]); an empty
    /// table is a model without the point.
    pub fn new(
        shares: Vec<[f32; 2]>,
        steps: usize,
        classes: usize,
    ) -> std::result::Result<Self, String> {
        if !shares.is_empty() && shares.len() != steps * classes {
            return Err(format!(
                "the intention point table has {} shares, not one per token of {steps} steps x {classes} classes",
                shares.len()
            ));
        }
        Ok(IntentionPoints { shares, classes })
    }

    /// Whether the expert takes no point.
    pub fn is_empty(&self) -> bool {
        self.shares.is_empty()
    }

    /// The point of one sample's tokens (x, y in [-1, 1]). Tokens come from the head's
    /// own classifier, labels or encoder, so each is below `classes`.
    pub fn point(&self, tokens: &[u32]) -> [f32; 2] {
        tokens
            .iter()
            .enumerate()
            .fold([0.0, 0.0], |[x, y], (step, &t)| {
                assert!(
                    (t as usize) < self.classes,
                    "intention token {t} of {} classes",
                    self.classes
                );
                let [dx, dy] = self.shares[step * self.classes + t as usize];
                [x + dx, y + dy]
            })
    }

    /// `[B, INTENTION_POINT_DIM]` rows of (x, y, 1) for the samples whose expert sees `tokens`, zeros for
    /// the others; `None` for a model without a point table.
    pub fn tensor(&self, tokens: &[Vec<u32>], seen: &[bool], device: &Device) -> Option<Tensor<2>> {
        if self.shares.is_empty() {
            return None;
        }
        let rows: Vec<f32> = tokens
            .iter()
            .zip(seen)
            .flat_map(|(row, &seen)| {
                let [x, y] = self.point(row);
                if seen { [x, y, 1.0] } else { [0.0; 3] }
            })
            .collect();
        Some(
            Tensor::<1>::from_floats(rows.as_slice(), device)
                .reshape([tokens.len(), INTENTION_POINT_DIM]),
        )
    }
}

/// Each token's share of the point: the head's decoding of `tokens` is
/// `decode(reference) + sum over steps of (decode(reference with that step's token) -
/// decode(reference))` for heads whose tokens each set a coordinate, with the reference
/// all zeros; the reference's own point is spread evenly over the steps. Checked on
/// every token row of a small head, on rows spread over the classes otherwise; a head
/// that decodes otherwise is refused.
pub fn point_shares(head: &dyn IntentionHead, image: ImageSize) -> Result<Vec<[f32; 2]>> {
    let (steps, classes) = (head.tokens_per_intention(), head.num_classes());
    if steps == 0 {
        return Err(HeadsError::Invalid(
            "model.intention_point needs intention tokens: set model.intention_head to axis_bins, grid_bins or loc_tokens".into(),
        ));
    }
    let point = |tokens: &[u32]| -> Result<[f32; 2]> {
        let p = head
            .decode(tokens, image)
            .map_err(|e| HeadsError::Invalid(format!("model.intention_point: {e}")))?;
        Ok([
            2.0 * p.x / image.width as f32 - 1.0,
            2.0 * p.y / image.height as f32 - 1.0,
        ])
    };
    let reference = vec![0u32; steps];
    let base = point(&reference)?;
    let mut shares = Vec::with_capacity(steps * classes);
    for step in 0..steps {
        for class in 0..classes {
            let mut tokens = reference.clone();
            tokens[step] = class as u32;
            let p = point(&tokens)?;
            shares.push([
                p[0] - base[0] + base[0] / steps as f32,
                p[1] - base[1] + base[1] / steps as f32,
            ]);
        }
    }
    let table = IntentionPoints::new(shares, steps, classes).map_err(HeadsError::Invalid)?;
    let rows: Vec<Vec<u32>> = match classes.checked_pow(steps as u32) {
        Some(all) if all <= 4096 => (0..all)
            .map(|mut i| {
                (0..steps)
                    .map(|_| {
                        let t = i % classes;
                        i /= classes;
                        t as u32
                    })
                    .collect()
            })
            .collect(),
        // Tokens other than the reference's, spread over the classes, and the last class
        // at every step.
        _ => (0..16)
            .map(|row| {
                (0..steps)
                    .map(|step| (1 + (row * 37 + step * 11) % (classes - 1)) as u32)
                    .collect()
            })
            .chain(std::iter::once(vec![classes as u32 - 1; steps]))
            .collect(),
    };
    for tokens in rows {
        let from_table = table.point(&tokens);
        let decoded = point(&tokens)?;
        if (from_table[0] - decoded[0]).abs() > 1e-4 || (from_table[1] - decoded[1]).abs() > 1e-4 {
            return Err(HeadsError::Invalid(format!(
                "model.intention_point: this intention head does not decode each token into its own coordinate (tokens {tokens:?} decode to {decoded:?}, not {from_table:?}); use axis_bins, grid_bins or loc_tokens"
            )));
        }
    }
    Ok(table.shares)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intention::{AxisBins, GridBins, LocTokens, NoIntention};
    use vlia_core::GazePoint;

    const IMAGE: ImageSize = ImageSize {
        width: 64,
        height: 64,
    };

    fn normalised(p: GazePoint) -> [f32; 2] {
        [2.0 * p.x / 64.0 - 1.0, 2.0 * p.y / 64.0 - 1.0]
    }

    fn table(head: &dyn IntentionHead) -> IntentionPoints {
        let shares = point_shares(head, IMAGE).unwrap();
        IntentionPoints::new(shares, head.tokens_per_intention(), head.num_classes()).unwrap()
    }

    #[test]
    fn the_table_gives_every_token_pair_the_heads_own_point() {
        let head = AxisBins::new(32);
        let points = table(&head);
        for x in 0..32 {
            for y in 0..32 {
                let expected = normalised(head.decode(&[x, y], IMAGE).unwrap());
                let got = points.point(&[x, y]);
                assert!(
                    (got[0] - expected[0]).abs() < 1e-5 && (got[1] - expected[1]).abs() < 1e-5,
                    "tokens ({x}, {y}): {got:?} against {expected:?}"
                );
            }
        }
        // The image's corners' bins are near -1 and +1: the point spans the image.
        assert!(points.point(&[0, 0])[0] < -0.9 && points.point(&[31, 31])[1] > 0.9);
    }

    #[test]
    fn paligemmas_location_tokens_y_first_get_their_own_point() {
        let head = LocTokens;
        let points = table(&head);
        for (y, x) in [(0, 0), (0, 1023), (512, 7), (1023, 300)] {
            let expected = normalised(head.decode(&[y, x], IMAGE).unwrap());
            let got = points.point(&[y, x]);
            assert!((got[0] - expected[0]).abs() < 1e-5 && (got[1] - expected[1]).abs() < 1e-5);
        }
    }

    #[test]
    fn a_one_token_grid_head_gets_its_own_point_too() {
        let head = GridBins::new(8);
        let points = table(&head);
        for cell in 0..head.num_classes() as u32 {
            let expected = normalised(head.decode(&[cell], IMAGE).unwrap());
            let got = points.point(&[cell]);
            assert!((got[0] - expected[0]).abs() < 1e-5 && (got[1] - expected[1]).abs() < 1e-5);
        }
    }

    /// Two tokens whose point is their product: no token owns a coordinate.
    #[derive(Debug)]
    struct ProductHead;

    impl IntentionHead for ProductHead {
        fn tokens_per_intention(&self) -> usize {
            2
        }
        fn num_classes(&self) -> usize {
            8
        }
        fn encode(&self, _: GazePoint, _: ImageSize) -> vlia_core::Result<Vec<u32>> {
            Ok(vec![0, 0])
        }
        fn decode(&self, tokens: &[u32], _: ImageSize) -> vlia_core::Result<GazePoint> {
            let v = (tokens[0] * tokens[1]) as f32;
            Ok(GazePoint::new(v, v))
        }
        fn loss(&self, logits: Tensor<3>, _: Tensor<2, Int>, _: Tensor<1>) -> Tensor<1> {
            logits.sum()
        }
    }

    #[test]
    fn heads_that_do_not_decode_token_by_token_are_refused() {
        let err = point_shares(&ProductHead, IMAGE).unwrap_err().to_string();
        assert!(err.contains("does not decode each token"), "{err}");
        let err = point_shares(&NoIntention, IMAGE).unwrap_err().to_string();
        assert!(err.contains("needs intention tokens"), "{err}");
    }

    #[test]
    fn samples_that_see_no_intention_get_a_zero_row_flagged_absent() {
        let points = table(&AxisBins::new(32));
        let device = Default::default();
        let rows = points
            .tensor(&[vec![31, 0], vec![31, 0]], &[true, false], &device)
            .unwrap()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let seen = points.point(&[31, 0]);
        assert_eq!(rows, vec![seen[0], seen[1], 1.0, 0.0, 0.0, 0.0]);
        assert!(IntentionPoints::new(vec![[0.0; 2]; 3], 2, 16).is_err());
        let none = IntentionPoints::default();
        assert!(none.tensor(&[vec![0, 0]], &[true], &device).is_none());
    }
}
