//! hand-sim: a rapier3d simulator of the RBO Hand 2 soft pneumatic hand (four fingers of one
//! bending actuator each, a thumb of three actuators: seven chambers), its binary-valve
//! pneumatics driven by pulse-width modulation at 5 Hz, and the valve, abacus and bottle
//! scenes of Gupta, Eppner, Levine, Abbeel (IROS 2016), implementing lfd-core's
//! `Environment`.

pub mod error;
pub mod hand;
pub mod measure;
pub mod objects;
pub mod params;
pub mod pneumatics;
pub mod recording;
pub mod scene;
pub mod scripted;
pub mod task;

pub use error::SimError;
pub use measure::Measure;
pub use objects::Measures;
pub use params::HandParams;
pub use pneumatics::{CHAMBERS, CHAMBER_NAMES};
pub use recording::{BodyPose, BodyRole, BodyShape, RecordedBody, RecordedFrame, RolloutRecording};
pub use scene::{EpisodeReport, Placement, Scene};
pub use scripted::OpenLoop;
pub use task::Task;
