//! [`Device`]: where the libtorch trainer keeps the network and runs its steps
//! (`policy.device`), and [`UnknownDevice`], the refusal of a name that is not one.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Where [`Trainer::Libtorch`](crate::Trainer::Libtorch) keeps the network's variables and
/// runs its forward passes, gradients and Adam steps: a training config's `policy.device`.
/// The native trainer and the saved policy's forward pass run on the CPU whatever it is;
/// CUDA needs the libtorch trainer (the run's config check) and a CUDA device visible to
/// libtorch (building the network fails otherwise, naming `cuda`).
///
/// A type rather than the config's text so that a misspelt device is refused when the
/// config is read, with the valid names, and so that every consumer handles every device.
/// Its text form is the config files' (`"cpu"`, `"cuda"`; [`Device::name`]), in TOML, in
/// the checkpoint's JSON and on display.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Device {
    /// The CPU (every preset's).
    Cpu,
    /// libtorch's first CUDA device (`tch::Device::Cuda(0)`).
    Cuda,
}

impl Device {
    /// Every device, in the order error messages list them.
    pub const ALL: [Device; 2] = [Device::Cpu, Device::Cuda];

    /// The device's name in config files.
    pub fn name(self) -> &'static str {
        match self {
            Device::Cpu => "cpu",
            Device::Cuda => "cuda",
        }
    }
}

/// A device name that is not one of [`Device::ALL`]'s; the message lists the valid names
/// (a config's error prefixes it with the key, `policy.device`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("expected {}, got \"{name}\"", valid_names())]
pub struct UnknownDevice {
    /// The name given.
    pub name: String,
}

/// `"cpu" or "cuda"`: the valid names, quoted as a config file writes them.
fn valid_names() -> String {
    let quoted: Vec<String> = Device::ALL
        .iter()
        .map(|d| format!("\"{}\"", d.name()))
        .collect();
    quoted.join(" or ")
}

impl std::fmt::Display for Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Device {
    type Err = UnknownDevice;

    fn from_str(name: &str) -> Result<Device, UnknownDevice> {
        Device::ALL
            .into_iter()
            .find(|d| d.name() == name)
            .ok_or_else(|| UnknownDevice { name: name.into() })
    }
}

impl Serialize for Device {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Device {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Device, D::Error> {
        let name = String::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Holder {
        device: Device,
    }

    #[test]
    fn names_round_trip_through_text_and_json() {
        for device in Device::ALL {
            assert_eq!(device.name().parse::<Device>(), Ok(device));
            assert_eq!(device.to_string(), device.name());
            let holder = Holder { device };
            let json = serde_json::to_string(&holder).unwrap();
            assert_eq!(json, format!("{{\"device\":\"{}\"}}", device.name()));
            assert_eq!(serde_json::from_str::<Holder>(&json).unwrap(), holder);
        }
    }

    #[test]
    fn an_unknown_name_is_refused_with_the_valid_names() {
        for bad in ["gpu", "CPU", "cuda:0", ""] {
            let err = bad.parse::<Device>().unwrap_err();
            assert_eq!(
                err.to_string(),
                format!("expected \"cpu\" or \"cuda\", got \"{bad}\"")
            );
            let json = format!("{{\"device\":\"{bad}\"}}");
            let err = serde_json::from_str::<Holder>(&json).unwrap_err();
            assert!(
                err.to_string().contains("expected \"cpu\" or \"cuda\""),
                "{err}"
            );
        }
    }
}
