//! Network weights as plain data: what the learner exports for the actors, free of
//! libtorch types so any transport (channel, shared memory, file) can carry it.

use std::mem::MaybeUninit;

use anyhow::{bail, ensure};
use tch::Tensor;

use crate::config::NetworkConfig;
use crate::networks::Architecture;

/// One named fp32 tensor. Its values are row-major, except that a 4-d [O, I, H, W]
/// tensor (a convolution's weight) holds them in [O, H, W, I] order: channels-last, the
/// layout the network keeps on the CPU, so exporting from it and loading into it are
/// plain copies.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedTensor {
    /// Parameter name from [`Architecture::param_specs`].
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Values, `shape.iter().product()` of them, in the order above.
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

pub(crate) const MAGIC: &[u8; 8] = b"ULWEIGHT";
/// fp32 values in [`NamedTensor`] order. Formats 1 and 2 (an older build's) held
/// convolutions row-major.
pub(crate) const FORMAT: u32 = 3;
/// bf16 values in [`NamedTensor`] order.
pub(crate) const FORMAT_BF16: u32 = 4;

/// How the values of [`PolicyWeights`] are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireFormat {
    /// fp32, exact.
    Fp32,
    /// bf16 (the upper half of the fp32 bits, rounded to nearest even): half the
    /// bytes, 8 mantissa bits.
    Bf16,
}

impl WireFormat {
    /// Bytes per value.
    fn width(self) -> usize {
        match self {
            Self::Fp32 => 4,
            Self::Bf16 => 2,
        }
    }

    fn code(self) -> u32 {
        match self {
            Self::Fp32 => FORMAT,
            Self::Bf16 => FORMAT_BF16,
        }
    }
}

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
                    .f_to_kind(tch::Kind::Float)?;
                // [O, I, H, W] as [O, H, W, I]: no copy when `t` is channels-last.
                let t = if t.dim() == 4 {
                    t.f_permute([0, 2, 3, 1])?
                } else {
                    t
                };
                let t = t.f_contiguous()?;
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
        check_layout(
            self.network,
            self.tensors
                .iter()
                .map(|t| (t.name.as_str(), t.shape.as_slice(), t.data.len())),
        )?;
        self.tensors
            .iter()
            .try_for_each(|t| check_in_bound(&t.name, &t.data))
    }

    /// fp32 CPU tensors in parameter order (after [`PolicyWeights::validate`]); 4-d
    /// ones have channels-last strides.
    pub fn to_tensors(&self) -> anyhow::Result<Vec<Tensor>> {
        self.validate()?;
        self.tensors
            .iter()
            .map(|t| stored_view(&Tensor::f_from_slice(&t.data)?, &t.shape))
            .collect()
    }

    /// Serialises to bytes (little-endian): magic, format, version, K, width divisor,
    /// tensor count, then per tensor its name, shape and values. Names and shapes are
    /// implied by the network, so only the values are large.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.encode(WireFormat::Fp32)
    }

    /// [`PolicyWeights::to_bytes`] with the values rounded to bf16 (2 bytes each);
    /// [`PolicyWeights::from_bytes`] reads both.
    pub fn to_bytes_bf16(&self) -> Vec<u8> {
        self.encode(WireFormat::Bf16)
    }

    /// The bytes in `format` as a new buffer.
    pub fn encode(&self, format: WireFormat) -> Vec<u8> {
        let len = self.encoded_len(format);
        let mut out = Vec::with_capacity(len);
        let _ = self.encode_into(&mut out.spare_capacity_mut()[..len], format);
        // SAFETY: `encode_into` wrote all `len` bytes.
        unsafe { out.set_len(len) };
        out
    }

    /// Length of the encoding in `format`.
    pub fn encoded_len(&self, format: WireFormat) -> usize {
        let tensors: usize = self
            .tensors
            .iter()
            .map(|t| 16 + t.name.len() + 8 * t.shape.len() + format.width() * t.data.len())
            .sum();
        MAGIC.len() + 4 + 4 * 8 + tensors
    }

    /// Writes the encoding in `format` into `out` (e.g. a shared-memory loan, so
    /// nothing is copied twice) and returns its CRC32, computed on the way. On return
    /// all of `out` is initialised.
    ///
    /// # Panics
    /// When `out` is not [`PolicyWeights::encoded_len`] long.
    pub fn encode_into(&self, out: &mut [MaybeUninit<u8>], format: WireFormat) -> u32 {
        assert_eq!(out.len(), self.encoded_len(format), "weights buffer length");
        let mut w = Writer {
            out,
            at: 0,
            hasher: crc32fast::Hasher::new(),
        };
        w.put(MAGIC);
        w.put(&format.code().to_le_bytes());
        for word in [
            self.version,
            self.network.critics as u64,
            self.network.width_divisor as u64,
            self.tensors.len() as u64,
        ] {
            w.put(&word.to_le_bytes());
        }
        for t in &self.tensors {
            w.put(&(t.name.len() as u64).to_le_bytes());
            w.put(t.name.as_bytes());
            w.put(&(t.shape.len() as u64).to_le_bytes());
            for &d in &t.shape {
                w.put(&(d as u64).to_le_bytes());
            }
            // Through a small buffer: the loop compiles to plain copies.
            let mut buf = [0u8; 4096];
            let per = buf.len() / format.width();
            for values in t.data.chunks(per) {
                let n = values.len() * format.width();
                match format {
                    WireFormat::Fp32 => {
                        for (b, v) in buf.chunks_exact_mut(4).zip(values) {
                            b.copy_from_slice(&v.to_le_bytes());
                        }
                    }
                    WireFormat::Bf16 => {
                        for (b, v) in buf.chunks_exact_mut(2).zip(values) {
                            b.copy_from_slice(&to_bf16(*v).to_le_bytes());
                        }
                    }
                }
                w.put(&buf[..n]);
            }
        }
        // What `encoded_len` promised, so callers may rely on `out` being initialised.
        assert_eq!(w.at, w.out.len(), "weights encoding length");
        w.hasher.finalize()
    }
}

/// `flat`, values in [`NamedTensor`] order, viewed as a tensor of `shape` (4-d: with
/// channels-last strides).
pub(crate) fn stored_view(flat: &Tensor, shape: &[usize]) -> anyhow::Result<Tensor> {
    let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
    Ok(match *dims.as_slice() {
        [o, i, h, w] => flat.f_view([o, h, w, i])?.f_permute([0, 3, 1, 2])?,
        _ => flat.f_view(dims.as_slice())?,
    })
}

/// Checks `(name, shape, value count)` of each tensor against the parameters of
/// `network`, in order.
pub(crate) fn check_layout<'a>(
    network: NetworkConfig,
    tensors: impl ExactSizeIterator<Item = (&'a str, &'a [usize], usize)>,
) -> anyhow::Result<()> {
    let specs = Architecture::new(network).param_specs();
    ensure!(
        specs.len() == tensors.len(),
        "weights hold {} tensors, the network ({network}) has {}",
        tensors.len(),
        specs.len()
    );
    for (spec, (name, shape, values)) in specs.iter().zip(tensors) {
        let expected: Vec<usize> = spec.shape.iter().map(|&d| d as usize).collect();
        ensure!(
            name == spec.name && shape == expected.as_slice() && values == spec.numel(),
            "weights tensor {name} {shape:?} ({values} values) does not match parameter {} {expected:?}",
            spec.name,
        );
    }
    Ok(())
}

/// The largest magnitude a weight may have. Training keeps weights orders of magnitude
/// smaller; a buggy or hostile learner's huge values (1e38) would make Q-values no mask
/// bias could order, so they are refused like NaN.
pub const MAX_ABS_WEIGHT: f32 = 1e6;

/// Whether every one of `values` is finite and within [`MAX_ABS_WEIGHT`]: a flag over
/// all of them (vectorised), no early exit. NaN fails the comparison.
pub(crate) fn all_in_bound(values: &[f32]) -> bool {
    values
        .iter()
        .fold(true, |ok, v| ok & (v.abs() <= MAX_ABS_WEIGHT))
}

/// An error naming tensor `name` when one of its `values` is NaN, infinite or beyond
/// [`MAX_ABS_WEIGHT`].
pub(crate) fn check_in_bound(name: &str, values: &[f32]) -> anyhow::Result<()> {
    // The search only on failure.
    if all_in_bound(values) {
        return Ok(());
    }
    let bad = values
        .iter()
        .find(|v| v.is_nan() || v.abs() > MAX_ABS_WEIGHT)
        .expect("a value out of bound");
    bail!(
        "weights tensor {name} holds {bad}, non-finite or beyond the bound of {MAX_ABS_WEIGHT:e} \
         on a weight's magnitude: refusing the weights"
    )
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

/// Fills a possibly uninitialised buffer front to back, hashing what it writes.
struct Writer<'a> {
    out: &'a mut [MaybeUninit<u8>],
    at: usize,
    hasher: crc32fast::Hasher,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.hasher.update(bytes);
        let dst = &mut self.out[self.at..self.at + bytes.len()];
        // SAFETY: `dst` holds `bytes.len()` bytes (the slice above is bounds-checked),
        // and `MaybeUninit<u8>` has the layout of `u8`.
        unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst.as_mut_ptr().cast(), bytes.len());
        }
        self.at += bytes.len();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoded_weights::EncodedWeights;

    fn weights() -> PolicyWeights {
        weights_of(NetworkConfig {
            critics: 2,
            width_divisor: 16,
            q_maps: 1,
            height_input: false,
        })
    }

    fn weights_of(network: NetworkConfig) -> PolicyWeights {
        let tensors = Architecture::new(network)
            .param_specs()
            .into_iter()
            .enumerate()
            .map(|(i, spec)| NamedTensor {
                name: spec.name.clone(),
                shape: spec.shape.iter().map(|&d| d as usize).collect(),
                // Values that bf16 cannot hold exactly, over several magnitudes.
                data: (0..spec.numel())
                    .map(|j| {
                        ((i * 7919 + j) as f32 * 0.618_034).sin() * 10f32.powi(j as i32 % 5 - 2)
                    })
                    .collect(),
            })
            .collect();
        PolicyWeights {
            version: 7,
            network,
            tensors,
        }
    }

    #[test]
    fn fp32_round_trip_is_exact_and_bf16_rounds_each_value() {
        let w = weights();
        let fp32 = w.to_bytes();
        assert_eq!(fp32.len(), w.encoded_len(WireFormat::Fp32));
        let mut out = vec![MaybeUninit::uninit(); fp32.len()];
        assert_eq!(
            w.encode_into(&mut out, WireFormat::Fp32),
            crc32fast::hash(&fp32),
            "the checksum of what it wrote"
        );
        assert_eq!(PolicyWeights::from_bytes(&fp32).unwrap(), w);
        let bf16 = w.to_bytes_bf16();
        assert_eq!(bf16.len(), w.encoded_len(WireFormat::Bf16));
        let back = PolicyWeights::from_bytes(&bf16).unwrap();
        for (a, b) in w.tensors.iter().zip(&back.tensors) {
            for (x, y) in a.data.iter().zip(&b.data) {
                assert_eq!(y.to_bits(), u32::from(to_bf16(*x)) << 16);
                assert!((x - y).abs() <= x.abs() / 256.0, "{x} -> {y}");
            }
        }
    }

    #[test]
    fn the_q_maps_and_the_height_input_are_read_from_the_shapes() {
        for (q_maps, height_input) in [(1, false), (3, false), (1, true), (3, true)] {
            let network = NetworkConfig {
                q_maps,
                height_input,
                ..weights().network
            };
            let w = weights_of(network);
            assert_eq!(
                PolicyWeights::from_bytes(&w.to_bytes()).unwrap().network,
                network
            );
        }
    }

    #[test]
    fn the_layout_is_the_documented_one() {
        let w = weights();
        let bytes = w.to_bytes();
        assert_eq!(&bytes[..8], MAGIC);
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), FORMAT);
        assert_eq!(u64::from_le_bytes(bytes[12..20].try_into().unwrap()), 7);
        let first = &w.tensors[0];
        let name_at = 44;
        assert_eq!(
            u64::from_le_bytes(bytes[name_at..name_at + 8].try_into().unwrap()),
            first.name.len() as u64
        );
        let values_at = name_at + 16 + first.name.len() + 8 * first.shape.len();
        assert_eq!(
            f32::from_le_bytes(bytes[values_at..values_at + 4].try_into().unwrap()),
            first.data[0]
        );
    }

    fn cpu_runtime(channels_last: bool) -> crate::Runtime {
        crate::Runtime {
            device: tch::Device::Cpu,
            compute: tch::Kind::Float,
            channels_last,
        }
    }

    /// Every parameter of `w` as zeros in `channels_last` layout where 4-d.
    fn destinations(w: &PolicyWeights, channels_last: bool) -> Vec<Tensor> {
        let runtime = cpu_runtime(channels_last);
        w.to_tensors()
            .unwrap()
            .iter()
            .map(|t| runtime.place(&t.zeros_like()).unwrap())
            .collect()
    }

    #[test]
    fn convolutions_travel_channels_last_and_are_placed_with_libtorch_strides() {
        // Each parameter holds 0, 1, 2, ... in row-major order of its shape.
        let network = weights().network;
        let params: Vec<Tensor> = Architecture::new(network)
            .param_specs()
            .iter()
            .map(|spec| {
                Tensor::arange(spec.numel() as i64, (tch::Kind::Float, tch::Device::Cpu))
                    .view(spec.shape.as_slice())
            })
            .collect();
        let w = PolicyWeights::from_tensors(1, network, &params).unwrap();
        let conv = w
            .tensors
            .iter()
            .find(|t| t.shape.len() == 4 && t.shape[1] > 1 && t.shape[2] * t.shape[3] > 1)
            .expect("a 3x3 convolution with several inputs");
        // Stored [O, H, W, I]: the second value is input channel 1 at (0, 0, 0).
        let spatial = (conv.shape[2] * conv.shape[3]) as f32;
        assert_eq!(conv.data[..2], [0.0, spatial], "{}", conv.name);
        let back = PolicyWeights::from_bytes(&w.to_bytes())
            .unwrap()
            .to_tensors()
            .unwrap();
        for channels_last in [false, true] {
            let runtime = cpu_runtime(channels_last);
            for (original, t) in params.iter().zip(&back) {
                let placed = runtime.adopt(t.shallow_clone()).unwrap();
                assert!(placed.equal(original), "values in their places");
                let expected: Vec<i64> = match *original.size() {
                    [_, i, h, w] if channels_last => vec![i * h * w, 1, w * i, i],
                    _ => original.stride(),
                };
                assert_eq!(placed.stride(), expected, "channels_last {channels_last}");
            }
        }
    }

    #[test]
    fn an_older_builds_row_major_payload_is_refused_saying_so() {
        let mut bytes = weights().to_bytes();
        for old in [1u32, 2] {
            bytes[8..12].copy_from_slice(&old.to_le_bytes());
            let error = PolicyWeights::from_bytes(&bytes).unwrap_err();
            let error = format!("{error:#}");
            assert!(
                error.contains("older build") && error.contains("one build"),
                "{error}"
            );
        }
    }

    #[test]
    fn a_payload_written_into_contiguous_or_channels_last_parameters_holds_its_values() {
        let w = weights();
        let bytes = w.to_bytes();
        let encoded = EncodedWeights::parse(&bytes).unwrap();
        let expected = w.to_tensors().unwrap();
        for channels_last in [false, true] {
            let mut params = destinations(&w, channels_last);
            let wanted = [
                crate::device::Layout::RowMajor,
                crate::device::Layout::ChannelsLast,
            ][usize::from(channels_last)];
            assert!(params.iter().all(|p| p.dim() != 4
                || crate::device::Layout::of(p) == [wanted]
                || p.size()[1] == 1
                || p.size()[2] * p.size()[3] == 1));
            let storage: Vec<i64> = params.iter().map(|p| p.data_ptr() as i64).collect();
            encoded
                .write_into(&mut params, Some(crc32fast::hash(&bytes)))
                .unwrap();
            for ((p, e), at) in params.iter().zip(&expected).zip(&storage) {
                assert_eq!(p.data_ptr() as i64, *at, "written in place");
                assert!(p.equal(e), "channels_last {channels_last}: values differ");
            }
        }
        assert_eq!(encoded.to_policy_weights().unwrap(), w);
    }

    #[test]
    fn a_payload_that_does_not_match_its_checksum_is_refused() {
        let w = weights();
        let sent = crc32fast::hash(&w.to_bytes());
        // One value changed on the way: still well-formed, no longer what was sent.
        let mut changed = w.clone();
        changed.tensors[0].data[1] += 1.0;
        let bytes = changed.to_bytes();
        let encoded = EncodedWeights::parse(&bytes).unwrap();
        let mut params = destinations(&w, true);
        let error = encoded
            .write_into(&mut params, Some(sent))
            .unwrap_err()
            .to_string();
        assert!(error.contains("arrived corrupt"), "{error}");
        encoded.write_into(&mut params, None).unwrap();
    }

    #[test]
    fn a_payload_with_a_nan_or_a_huge_value_is_refused_naming_its_tensor() {
        let mut huge = weights();
        huge.tensors[0].data[0] = 1e38;
        let error = EncodedWeights::parse(&huge.to_bytes())
            .unwrap()
            .write_into(&mut destinations(&weights(), true), None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("beyond the bound"), "{error}");
        let mut w = weights();
        let poisoned = w.tensors.len() - 2;
        w.tensors[poisoned].data[0] = f32::NAN;
        let bytes = w.to_bytes();
        let encoded = EncodedWeights::parse(&bytes).unwrap();
        let mut params = destinations(&weights(), true);
        let error = encoded
            .write_into(&mut params, None)
            .unwrap_err()
            .to_string();
        let name = &w.tensors[poisoned].name;
        assert!(
            error.contains("non-finite") && error.contains(name.as_str()),
            "{error}"
        );
        assert!(encoded.to_tensors().is_err());
        assert!(encoded.to_policy_weights().is_err());
    }

    #[test]
    #[should_panic(expected = "weights buffer length")]
    fn a_buffer_of_another_length_is_refused() {
        let w = weights();
        let mut out = vec![MaybeUninit::uninit(); w.encoded_len(WireFormat::Fp32) - 1];
        w.encode_into(&mut out, WireFormat::Fp32);
    }
}
