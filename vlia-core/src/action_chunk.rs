//! Which frames of an episode an action chunk reads, and which of its steps are padding.
//!
//! A chunk that starts near an episode's end runs past its last frame. Like LeRobot's
//! clamped `delta_timestamps` query, those steps repeat the last frame and are flagged
//! (LeRobot's `action_is_pad`), so that training can leave them out of the loss and
//! metrics can skip them. Every sample source builds its chunks here.

/// The frame index of each step of a chunk, and whether the step lies past the episode.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkSteps {
    /// `[H]` frame indices, clamped to the episode's last frame.
    pub frames: Vec<usize>,
    /// `[H]`, true where the step's frame lies past the episode's end.
    pub is_pad: Vec<bool>,
}

impl ChunkSteps {
    /// The `horizon` steps that start at frame `first` of an episode whose last frame is
    /// `last` (frame indices may be offset, e.g. rows of a table, as long as both are).
    pub fn new(first: usize, horizon: usize, last: usize) -> ChunkSteps {
        let (frames, is_pad) = (first..first + horizon)
            .map(|frame| (frame.min(last), frame > last))
            .unzip();
        ChunkSteps { frames, is_pad }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_past_the_end_repeat_the_last_frame_and_are_padding() {
        let steps = ChunkSteps::new(7, 4, 8);
        assert_eq!(steps.frames, [7, 8, 8, 8]);
        assert_eq!(steps.is_pad, [false, false, true, true]);
    }

    #[test]
    fn a_chunk_inside_the_episode_has_no_padding() {
        let steps = ChunkSteps::new(100, 3, 200);
        assert_eq!(steps.frames, [100, 101, 102]);
        assert_eq!(steps.is_pad, [false; 3]);
    }
}
