//! Where a model runs: `--device auto|cpu|cuda[:N]` of train, eval, predict, bench and
//! reproduce. The installed libtorch is a CUDA build, so the CUDA path is the same code as the
//! CPU one with the VarStore and the batches on the GPU (training's fused Adam step falls back
//! to libtorch's ops there).

use crate::ModelError;
use tch::Device;

/// A device as the user names it; [`DeviceChoice::resolve`] turns it into a tch device.
///
/// The default is the CPU, not `auto`: the committed study and every bit-for-bit check are CPU
/// results, and a GPU changes the numerics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// The first CUDA device when libtorch sees one, else the CPU.
    Auto,
    #[default]
    Cpu,
    /// CUDA device `N` (`cuda` = `cuda:0`).
    Cuda(usize),
}

impl DeviceChoice {
    /// The tch device; CUDA that this process cannot use (no driver, no GPU, index out of
    /// range) is an error, never a silent fall-back to the CPU.
    pub fn resolve(self) -> Result<Device, ModelError> {
        match self {
            DeviceChoice::Cpu => Ok(Device::Cpu),
            DeviceChoice::Auto => Ok(Device::cuda_if_available()),
            DeviceChoice::Cuda(n) => {
                let count = if tch::Cuda::is_available() { tch::Cuda::device_count() as usize } else { 0 };
                if n < count {
                    Ok(Device::Cuda(n))
                } else if count == 0 {
                    Err(ModelError::Device {
                        requested: self,
                        reason: "libtorch sees no CUDA device here (no GPU, or no driver); use --device cpu or auto"
                            .into(),
                    })
                } else {
                    Err(ModelError::Device {
                        requested: self,
                        reason: format!("libtorch sees {count} CUDA device(s), cuda:0 to cuda:{}", count - 1),
                    })
                }
            }
        }
    }
}

/// A tch device as `--device` spells it (`cpu`, `cuda:N`), for output that says where a model ran.
pub fn device_name(device: Device) -> String {
    match device {
        Device::Cpu => "cpu".into(),
        Device::Cuda(n) => format!("cuda:{n}"),
        other => format!("{other:?}").to_lowercase(),
    }
}

impl std::fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceChoice::Auto => f.write_str("auto"),
            DeviceChoice::Cpu => f.write_str("cpu"),
            DeviceChoice::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl std::str::FromStr for DeviceChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("unknown device '{s}' (expected auto, cpu, cuda or cuda:N)");
        match s {
            "auto" => Ok(DeviceChoice::Auto),
            "cpu" => Ok(DeviceChoice::Cpu),
            "cuda" => Ok(DeviceChoice::Cuda(0)),
            _ => s.strip_prefix("cuda:").and_then(|n| n.parse().ok()).map(DeviceChoice::Cuda).ok_or_else(bad),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_are_named_as_the_flag_spells_them() {
        assert_eq!(device_name(Device::Cpu), "cpu");
        assert_eq!(device_name(Device::Cuda(1)), "cuda:1");
        assert_eq!(device_name(Device::Cuda(1)).parse::<DeviceChoice>(), Ok(DeviceChoice::Cuda(1)));
    }

    #[test]
    fn spellings_round_trip_and_typos_are_refused() {
        for (s, d) in [
            ("auto", DeviceChoice::Auto),
            ("cpu", DeviceChoice::Cpu),
            ("cuda", DeviceChoice::Cuda(0)),
            ("cuda:3", DeviceChoice::Cuda(3)),
        ] {
            assert_eq!(s.parse::<DeviceChoice>(), Ok(d));
            assert_eq!(d.to_string().parse::<DeviceChoice>(), Ok(d));
        }
        for bad in ["gpu", "cuda:", "cuda:x", "CPU", ""] {
            let e = bad.parse::<DeviceChoice>().unwrap_err();
            assert!(e.contains(&format!("'{bad}'")) && e.contains("cuda:N"), "{e}");
        }
    }

    /// The CUDA path is selected by the choice: a model built on the resolved device has its
    /// weights there, and a CUDA device this machine lacks is an error naming the choice.
    #[test]
    fn resolve_selects_the_device_or_says_why_not() {
        assert_eq!(DeviceChoice::Cpu.resolve().unwrap(), Device::Cpu);
        let auto = DeviceChoice::Auto.resolve().unwrap();
        assert_eq!(auto, Device::cuda_if_available());
        let vs = tch::nn::VarStore::new(auto);
        let m =
            crate::build_model(&vs.root(), &crate::ModelConfig::quick(crate::ModelKind::Sgfn), 5, 3, 3, None).unwrap();
        assert_eq!(m.device(), auto);
        if tch::Cuda::is_available() {
            assert_eq!(DeviceChoice::Cuda(0).resolve().unwrap(), Device::Cuda(0));
        } else {
            eprintln!("no CUDA device here: checking the refusal only");
            let e = DeviceChoice::Cuda(0).resolve().unwrap_err().to_string();
            assert!(e.contains("--device cuda:0") && e.contains("no CUDA device"), "{e}");
        }
        let far = DeviceChoice::Cuda(999).resolve().unwrap_err().to_string();
        assert!(far.contains("--device cuda:999"), "{far}");
    }
}
