//! The epoch loop of one policy update, shared by both trainers: the update's rows as the
//! network sees them ([`RegressionRows`]), minibatches in a seeded shuffle, and early stopping
//! on a held-out share, over the steps a trainer provides ([`OptimiserSteps`]).

use gps::{EarlyStopping, FitSettings};

use crate::error::PolicyError;
use crate::snapshot::DenseLayer;

/// One policy update's rows in f32: normalised inputs z [N, dX], targets u [N, dU],
/// precisions P [N, dU, dU], weights w [N] (averaging one), and the action normalisation
/// (offset o and scale s, [dU]).
#[derive(Debug, Clone, PartialEq)]
pub struct RegressionRows {
    pub state_dim: usize,
    pub action_dim: usize,
    pub inputs: Vec<f32>,
    pub targets: Vec<f32>,
    pub precisions: Vec<f32>,
    pub weights: Vec<f32>,
    pub offset: Vec<f32>,
    pub scale: Vec<f32>,
}

/// Rows `0..n` split for early stopping: a held-out share drawn by a generator of its own
/// (seeded from the update's shuffle seed), and the rest, in ascending order, to train on.
fn split_rows(n: usize, stopping: &EarlyStopping, seed: u64) -> (Vec<i64>, Vec<i64>) {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut rows: Vec<i64> = (0..n as i64).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x4845_4c44_4f55_5400);
    rows.shuffle(&mut rng);
    let held = ((n as f64 * stopping.validation_fraction).round() as usize).clamp(1, n - 1);
    let mut train = rows[held..].to_vec();
    train.sort_unstable();
    let mut held_out = rows[..held].to_vec();
    held_out.sort_unstable();
    (train, held_out)
}

/// What the epoch loop of a policy update needs of a [`Trainer`](crate::Trainer).
pub trait OptimiserSteps {
    /// One Adam step on the minibatch `rows`; returns its loss before the step.
    fn step(&mut self, rows: &[i64]) -> Result<f64, PolicyError>;
    /// The loss on `rows`, without a gradient.
    fn loss(&mut self, rows: &[i64]) -> Result<f64, PolicyError>;
    /// The current weights.
    fn layers(&self) -> Result<Vec<DenseLayer>, PolicyError>;
    /// Replaces the weights (not the optimiser's moments), as restoring a best epoch does.
    fn set_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError>;
}

/// Adam on minibatches of the `n` rows for `settings.epochs` epochs, in an order seeded by the
/// shuffle seed; with early stopping, on the training share only, stopping once the held-out
/// loss has not improved for `patience` epochs and keeping the weights of its best epoch.
/// Returns the last epoch's mean training loss and the epochs run.
pub fn run_epochs(
    steps: &mut impl OptimiserSteps,
    n: usize,
    settings: &FitSettings,
) -> Result<(f64, usize), PolicyError> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    // A batch of one row has nothing to hold out: it trains on all of it.
    let stopping = settings.early_stopping.filter(|_| n >= 2);
    let (mut order, held_out) = match &stopping {
        None => ((0..n as i64).collect(), Vec::new()),
        Some(stopping) => split_rows(n, stopping, settings.shuffle_seed),
    };
    let mut best: Option<(f64, Vec<DenseLayer>)> = None;
    let mut since_best = 0;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.shuffle_seed);
    let mut last_loss = f64::NAN;
    let mut epochs = 0;
    for _ in 0..settings.epochs {
        epochs += 1;
        order.shuffle(&mut rng);
        let (mut sum, mut count) = (0.0, 0.0);
        for chunk in order.chunks(settings.batch_size) {
            sum += steps.step(chunk)? * chunk.len() as f64;
            count += chunk.len() as f64;
        }
        last_loss = sum / count;
        let Some(stopping) = &stopping else {
            continue;
        };
        let held = steps.loss(&held_out)?;
        if best.as_ref().is_none_or(|(b, _)| held < *b) {
            best = Some((held, steps.layers()?));
            since_best = 0;
        } else {
            since_best += 1;
            if since_best >= stopping.patience {
                break;
            }
        }
    }
    if let Some((_, layers)) = best {
        steps.set_layers(&layers)?;
    }
    Ok((last_loss, epochs))
}
