//! Network weights as plain data: what the learner exports for the actors, free of
//! libtorch types so any transport (channel, shared memory, file) can carry it.

use anyhow::{Context, bail, ensure};
use tch::Tensor;

use crate::config::NetworkConfig;
use crate::networks::Architecture;

/// One named fp32 tensor, row-major (contiguous NCHW for conv weights).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedTensor {
    /// Parameter name from [`Architecture::param_specs`].
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, `shape.iter().product()` of them.
    pub data: Vec<f32>,
}

/// A versioned snapshot of the target critics (what the actors act with).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyWeights {
    /// Learner update count when exported; actors tag transitions with it.
    pub version: u64,
    /// Shape of the network the tensors belong to.
    pub network: NetworkConfig,
    /// Every parameter, in [`Architecture::param_specs`] order.
    pub tensors: Vec<NamedTensor>,
}

const MAGIC: &[u8; 8] = b"ULWEIGHT";
const FORMAT: u32 = 1;
/// [`FORMAT`] with every value as bf16 (the upper half of its fp32 bits, rounded to
/// nearest even): half the bytes, for weights crossing a network.
const FORMAT_BF16: u32 = 2;

impl PolicyWeights {
    /// Copies `params` (any device, kind and layout) to plain fp32 data.
    pub fn from_tensors(
        version: u64,
        network: NetworkConfig,
        params: &[Tensor],
    ) -> anyhow::Result<Self> {
        let specs = Architecture::new(network).param_specs();
        ensure!(
            specs.len() == params.len(),
            "weights: {} tensors for {} parameters",
            params.len(),
            specs.len()
        );
        let tensors = specs
            .into_iter()
            .zip(params)
            .map(|(spec, t)| {
                let t = t
                    .f_detach()?
                    .f_to_device(tch::Device::Cpu)?
                    .f_to_kind(tch::Kind::Float)?
                    .f_contiguous()?;
                let mut data = vec![0f32; spec.numel()];
                t.f_copy_data(&mut data, spec.numel())?;
                Ok(NamedTensor {
                    name: spec.name,
                    shape: spec.shape.iter().map(|&d| d as usize).collect(),
                    data,
                })
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(Self {
            version,
            network,
            tensors,
        })
    }

    /// Checks names, shapes and values against the architecture: a mismatch or a
    /// non-finite value is an error naming the tensor.
    pub fn validate(&self) -> anyhow::Result<()> {
        let specs = Architecture::new(self.network).param_specs();
        ensure!(
            specs.len() == self.tensors.len(),
            "weights hold {} tensors, the network (K = {}, width divisor {}) has {}",
            self.tensors.len(),
            self.network.critics,
            self.network.width_divisor,
            specs.len()
        );
        for (spec, t) in specs.iter().zip(&self.tensors) {
            let shape: Vec<usize> = spec.shape.iter().map(|&d| d as usize).collect();
            ensure!(
                t.name == spec.name && t.shape == shape && t.data.len() == spec.numel(),
                "weights tensor {} {:?} ({} values) does not match parameter {} {:?}",
                t.name,
                t.shape,
                t.data.len(),
                spec.name,
                shape
            );
            if let Some(bad) = t.data.iter().find(|v| !v.is_finite()) {
                bail!(
                    "weights tensor {} holds a non-finite value ({bad}): refusing NaN/inf weights",
                    t.name
                );
            }
        }
        Ok(())
    }

    /// fp32 CPU tensors in parameter order (after [`PolicyWeights::validate`]).
    pub fn to_tensors(&self) -> anyhow::Result<Vec<Tensor>> {
        self.validate()?;
        self.tensors
            .iter()
            .map(|t| {
                let shape: Vec<i64> = t.shape.iter().map(|&d| d as i64).collect();
                Ok(Tensor::f_from_slice(&t.data)?.f_view(shape.as_slice())?)
            })
            .collect()
    }

    /// Serialises to bytes (little-endian): magic, format, version, K, width divisor,
    /// tensor count, then per tensor its name, shape and values. Names and shapes are
    /// implied by the network, so only the values are large.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.encode(false)
    }

    /// [`PolicyWeights::to_bytes`] with the values rounded to bf16 (2 bytes each);
    /// [`PolicyWeights::from_bytes`] reads both.
    pub fn to_bytes_bf16(&self) -> Vec<u8> {
        self.encode(true)
    }

    fn encode(&self, bf16: bool) -> Vec<u8> {
        let values: usize = self.tensors.iter().map(|t| t.data.len()).sum();
        let mut out = Vec::with_capacity(64 + values * 4 + self.tensors.len() * 64);
        out.extend_from_slice(MAGIC);
        let format = if bf16 { FORMAT_BF16 } else { FORMAT };
        out.extend_from_slice(&format.to_le_bytes());
        for word in [
            self.version,
            self.network.critics as u64,
            self.network.width_divisor as u64,
            self.tensors.len() as u64,
        ] {
            out.extend_from_slice(&word.to_le_bytes());
        }
        for t in &self.tensors {
            out.extend_from_slice(&(t.name.len() as u64).to_le_bytes());
            out.extend_from_slice(t.name.as_bytes());
            out.extend_from_slice(&(t.shape.len() as u64).to_le_bytes());
            for &d in &t.shape {
                out.extend_from_slice(&(d as u64).to_le_bytes());
            }
            for v in &t.data {
                if bf16 {
                    out.extend_from_slice(&to_bf16(*v).to_le_bytes());
                } else {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        out
    }

    /// Parses [`PolicyWeights::to_bytes`] (or [`PolicyWeights::to_bytes_bf16`]) output
    /// and validates it.
    pub fn from_bytes(bytes: &[u8]) -> anyhow::Result<Self> {
        let mut r = Reader { bytes, at: 0 };
        ensure!(r.take(8)? == MAGIC, "not a policy-weights blob (bad magic)");
        let format = u32::from_le_bytes(r.take(4)?.try_into()?);
        ensure!(
            format == FORMAT || format == FORMAT_BF16,
            "policy-weights format {format}, this build reads {FORMAT} (fp32) and {FORMAT_BF16} (bf16)"
        );
        let width: usize = if format == FORMAT_BF16 { 2 } else { 4 };
        let version = r.u64()?;
        let network = NetworkConfig {
            critics: r.u64()? as usize,
            width_divisor: r.u64()? as usize,
        };
        network.validate().context("policy-weights blob")?;
        let count = r.u64()? as usize;
        ensure!(
            count <= 10_000,
            "policy-weights blob claims {count} tensors"
        );
        let mut tensors = Vec::with_capacity(count);
        for _ in 0..count {
            let name_len = r.u64()? as usize;
            let name = String::from_utf8(r.take(name_len)?.to_vec())
                .context("tensor name is not UTF-8")?;
            let rank = r.u64()? as usize;
            ensure!(rank <= 8, "tensor {name} claims rank {rank}");
            let shape = (0..rank)
                .map(|_| Ok(r.u64()? as usize))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let bytes = shape
                .iter()
                .try_fold(width, |n, &d| n.checked_mul(d))
                .with_context(|| {
                    format!("tensor {name} claims shape {shape:?}: its size overflows")
                })?;
            let raw = r.take(bytes)?;
            let data = if width == 2 {
                raw.chunks_exact(2)
                    .map(|c| f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16))
                    .collect()
            } else {
                raw.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect()
            };
            tensors.push(NamedTensor { name, shape, data });
        }
        ensure!(
            r.at == bytes.len(),
            "policy-weights blob has {} trailing bytes",
            bytes.len() - r.at
        );
        let weights = Self {
            version,
            network,
            tensors,
        };
        weights.validate()?;
        Ok(weights)
    }
}

/// `v` rounded to the nearest bf16 (ties to even); NaN stays NaN.
fn to_bf16(v: f32) -> u16 {
    let bits = v.to_bits();
    if v.is_nan() {
        return ((bits >> 16) | 0x40) as u16;
    }
    let round = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round) >> 16) as u16
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> anyhow::Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            bail!("policy-weights blob is truncated at byte {}", self.at)
        };
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }

    fn u64(&mut self) -> anyhow::Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into()?))
    }
}
