//! Gradient-boosted trees on hand features of the patch: the second half of the scorer.
//!
//! Measured on the same fresh rows (docs/experiments.md), trees on plane and
//! quadratic fits of the patch make fewer *confident leaks* than the CNN (grasps predicted to
//! seal well that do not seal, which is what a planner's regret@1 is made of), and the CNN
//! ranks the best sealed grasps better (top-10, fully sealed Spearman). A weighted mean of
//! the two on the log scale, `q = exp(w ln(1 + q_cnn) + (1 − w) ln(1 + q_trees)) − 1`, keeps
//! most of both. `suction-train trees` fits them beside a trained model (`trees.json` in its
//! run folder) and [`crate::Scorer::load`] then scores with the mix. On the labels the mix
//! meets the training targets where the network alone misses regret@1 on about half the
//! fresh datasets; on the planner's own candidates it ranks as well or better, and in
//! simulated picking the two are within noise (docs/experiments.md). So the `default`
//! training preset fits them (`[trees]` in its config, fitted by [`crate::train`] after the
//! network); `make train TREES=0` leaves them out.
//!
//! [`features`] holds the hand features of one patch, [`model`] the fitted pair of boosters
//! and their file (`trees.json`).
//!
//! The trees copy the CNN's decomposition of the label `(1 − s) F_N + s q_s`: a classifier
//! with the logistic loss on the sealed share `s`, and a regressor on `ln(1 + q_s)` over the
//! rows that seal (weighted by `s`), combined as `(1 − p̂) F_N + p̂ q̂_s`. The booster is
//! `forust-ml` (XGBoost's algorithm in pure Rust, deterministic for any thread count): no
//! C++ library to build, and it fits 100,000 rows in under a minute on 2 cores.

mod features;
mod model;

pub use crate::card::TreesCard;
pub use crate::config::TreeSettings;
pub use features::{FEATURES, features};
pub use model::{TREES_FILE, Trees};
