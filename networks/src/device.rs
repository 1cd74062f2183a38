//! Device and precision choice: where tensors live, in which kind the passes run, and
//! in which memory layout.

use anyhow::{Context, bail};
use tch::{Device, Kind, Tensor};

use crate::config::{DeviceChoice, LearnerConfig, Precision};
use crate::networks::SIDE;
use unload_types::{OBS_BYTES, OBS_CHANNELS};

/// Resolved execution settings shared by the learner and the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Runtime {
    /// Device of every tensor.
    pub device: Device,
    /// Kind of the forward/backward passes: `Float` or `BFloat16`.
    pub compute: Kind,
    /// Whether 4-d tensors use the channels-last (NHWC) layout.
    pub channels_last: bool,
}

impl Runtime {
    /// Resolves the configured device and precision. `Precision::Auto` picks bf16 when
    /// the device has fast bf16 arithmetic (CPU: AVX512-BF16 or AMX-BF16 with oneDNN;
    /// CUDA: a bf16 convolution runs), otherwise fp32.
    ///
    /// Channels-last is dropped for fp32 on the CPU when the network is narrower than
    /// width / 4: oneDNN's fp32 1x1-convolution weight-gradient kernel crashes
    /// (SIGSEGV) on channels-last layers of 1-2 channels (measured with libtorch 2.11).
    pub fn new(config: &LearnerConfig) -> anyhow::Result<Self> {
        let mut runtime = Self::resolve(config.device, config.precision, config.channels_last)?;
        if runtime.compute == Kind::Float
            && runtime.device == Device::Cpu
            && config.network.width_divisor > 4
        {
            runtime.channels_last = false;
        }
        Ok(runtime)
    }

    fn resolve(
        device: DeviceChoice,
        precision: Precision,
        channels_last: bool,
    ) -> anyhow::Result<Self> {
        let device = match device {
            DeviceChoice::Cpu => Device::Cpu,
            DeviceChoice::Cuda => cuda_device()?,
        };
        let compute = match precision {
            Precision::Fp32 => Kind::Float,
            Precision::Bf16 => Kind::BFloat16,
            Precision::Auto if fast_bf16(device) => Kind::BFloat16,
            Precision::Auto => Kind::Float,
        };
        Ok(Self {
            device,
            compute,
            channels_last,
        })
    }

    /// A short name of the mode, e.g. `bf16-channels-last-cpu`.
    pub fn mode(&self) -> String {
        let kind = if self.compute == Kind::BFloat16 {
            "bf16"
        } else {
            "fp32"
        };
        let layout = if self.channels_last {
            "channels-last"
        } else {
            "contiguous"
        };
        let device = if self.device == Device::Cpu {
            "cpu"
        } else {
            "cuda"
        };
        format!("{kind}-{layout}-{device}")
    }

    /// `t`, a tensor nothing else holds, in the compute kind on the device in this
    /// layout: `t` itself when it already is (no copy), else [`Runtime::place`].
    pub fn adopt(&self, t: Tensor) -> anyhow::Result<Tensor> {
        let t = t.f_to_kind(self.compute)?;
        if t.device() == self.device && t.stride() == self.strides(&t.size()) {
            return Ok(t);
        }
        self.place(&t)
    }

    /// A fresh copy of `t` (own storage, no grad tracking) on the device in this layout,
    /// keeping its kind.
    pub fn place(&self, t: &Tensor) -> anyhow::Result<Tensor> {
        let size = t.size();
        let mut fresh =
            Tensor::f_empty_strided(&size, self.strides(&size), (t.kind(), self.device))?;
        fresh.f_copy_(&t.f_detach()?)?;
        Ok(fresh)
    }

    /// The strides of a tensor of `size` in this layout.
    fn strides(&self, size: &[i64]) -> Vec<i64> {
        let layout = if self.channels_last && size.len() == 4 {
            Layout::ChannelsLast
        } else {
            Layout::RowMajor
        };
        layout.strides(size)
    }

    /// `n` HWC u8 frames ([`OBS_BYTES`] each) as a network input `[n, channels, 64, 64]`
    /// of their first `channels` channels: x/255 - 0.5 in fp32, then cast to the compute
    /// kind.
    pub fn images(&self, frames: &[u8], n: usize, channels: usize) -> anyhow::Result<Tensor> {
        let expected = n * OBS_BYTES;
        if frames.len() != expected {
            bail!(
                "expected {n} 64x64 frames ({expected} bytes), got {} bytes",
                frames.len()
            );
        }
        let hwc = Tensor::f_from_slice(frames)?
            .f_view([n as i64, SIDE, SIDE, OBS_CHANNELS as i64])?
            .f_narrow(3, 0, channels.min(OBS_CHANNELS) as i64)?
            .f_to_device(self.device)?
            .f_to_kind(Kind::Float)?
            .f_contiguous()?;
        let scaled = (hwc / 255.0 - 0.5).f_to_kind(self.compute)?;
        // HWC data permuted to NCHW is already channels-last.
        let nchw = scaled.f_permute([0, 3, 1, 2])?;
        Ok(if self.channels_last {
            nchw
        } else {
            nchw.f_contiguous()?
        })
    }

    /// `params` cast to the compute kind (a no-op for fp32). The cast is part of the
    /// autograd graph, so gradients reach the fp32 masters.
    pub fn compute_params(&self, params: &[Tensor]) -> anyhow::Result<Vec<Tensor>> {
        params
            .iter()
            .map(|p| {
                Ok(if p.kind() == self.compute {
                    p.shallow_clone()
                } else {
                    p.f_to_kind(self.compute)?
                })
            })
            .collect()
    }
}

/// How a dense tensor lays out its values in memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Row-major (contiguous).
    RowMajor,
    /// A 4-d [O, I, H, W] tensor stored as [O, H, W, I].
    ChannelsLast,
}

impl Layout {
    /// The strides of a tensor of `size` (4-d for [`Layout::ChannelsLast`]) in this
    /// layout, exactly as libtorch makes them (size-1 dimensions included: libtorch reads
    /// a layout's strides to choose its convolution kernels).
    pub fn strides(self, size: &[i64]) -> Vec<i64> {
        if let (Self::ChannelsLast, &[_, i, h, w]) = (self, size) {
            let (i, h, w) = (i.max(1), h.max(1), w.max(1));
            return vec![i * h * w, 1, w * i, i];
        }
        let mut strides = vec![1; size.len()];
        for k in (0..size.len().saturating_sub(1)).rev() {
            strides[k] = strides[k + 1] * size[k + 1].max(1);
        }
        strides
    }

    /// The layouts `t`'s strides agree with (both, when dimensions of size 1 make them
    /// the same; none for any other strides).
    pub fn of(t: &Tensor) -> Vec<Layout> {
        let (shape, strides) = (t.size(), t.stride());
        let agrees = |layout: Layout| {
            let expected = layout.strides(&shape);
            (0..shape.len()).all(|k| shape[k] <= 1 || strides[k] == expected[k])
        };
        [Layout::RowMajor, Layout::ChannelsLast]
            .into_iter()
            .filter(|&layout| (layout == Layout::RowMajor || shape.len() == 4) && agrees(layout))
            .collect()
    }
}

fn cuda_device() -> anyhow::Result<Device> {
    #[cfg(feature = "cuda")]
    load_torch_cuda();
    if tch::Cuda::is_available() {
        return Ok(Device::Cuda(0));
    }
    if cfg!(feature = "cuda") {
        bail!(
            "device = \"cuda\" but libtorch sees no CUDA GPU (driver missing or no GPU); use device = \"cpu\""
        )
    }
    bail!(
        "device = \"cuda\" needs a build with the `cuda` feature (cargo build --release --features cuda, \
         or scripts/gpu_check.sh) and a GPU; use device = \"cpu\" otherwise"
    )
}

/// Loads libtorch_cuda (once, before libtorch first asks for CUDA) so its CUDA hooks
/// register even in binaries whose link dropped it: the rpath's copy first, then the
/// one of the libtorch this crate was built against.
#[cfg(feature = "cuda")]
fn load_torch_cuda() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let mut candidates = vec!["libtorch_cuda.so".to_string()];
        if let Some(root) = option_env!("LIBTORCH") {
            candidates.push(format!("{root}/lib/libtorch_cuda.so"));
        }
        for name in candidates {
            let Ok(name) = std::ffi::CString::new(name) else {
                continue;
            };
            // SAFETY: dlopen with a valid C string; the handle is kept for the process.
            let handle = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
            if !handle.is_null() {
                return;
            }
        }
    });
}

/// Whether bf16 convolutions run at full speed on `device`.
fn fast_bf16(device: Device) -> bool {
    match device {
        Device::Cpu => tch::utils::has_mkldnn() && cpu_has_bf16(),
        _ => bf16_conv_runs(device).is_ok(),
    }
}

fn cpu_has_bf16() -> bool {
    let Ok(info) = std::fs::read_to_string("/proc/cpuinfo") else {
        return false;
    };
    info.lines()
        .find(|line| line.starts_with("flags"))
        .is_some_and(|flags| {
            flags
                .split_whitespace()
                .any(|f| f == "avx512_bf16" || f == "amx_bf16")
        })
}

fn bf16_conv_runs(device: Device) -> anyhow::Result<()> {
    let x = Tensor::f_ones([1, 4, 8, 8], (Kind::BFloat16, device))?;
    let w = Tensor::f_ones([4, 4, 3, 3], (Kind::BFloat16, device))?;
    let _ = x
        .f_conv2d::<Tensor>(&w, None, [1, 1], [1, 1], [1, 1], 1)
        .context("bf16 convolution")?;
    Ok(())
}

/// Limits libtorch's CPU thread pool of this process to `threads` (an actor process
/// runs batch-1 forward passes: one thread each keeps N actors and a learner from
/// oversubscribing the cores).
pub fn set_cpu_threads(threads: usize) {
    tch::set_num_threads(threads.max(1) as i32);
}

/// A 1-d tensor's values as fp32 on the host.
pub fn to_vec(t: &Tensor) -> anyhow::Result<Vec<f32>> {
    let t = t
        .f_to_device(tch::Device::Cpu)?
        .f_to_kind(Kind::Float)?
        .f_contiguous()?;
    let mut out = vec![0f32; t.numel()];
    let n = out.len();
    t.f_copy_data(&mut out, n)?;
    Ok(out)
}
