//! A weights payload read where it lies (a shared-memory sample, a file's bytes): the
//! header and every tensor's name and shape are checked against the network first, then
//! the values are decoded once, straight into what the caller keeps (plain data or the
//! tensors an actor's policy acts with).

use anyhow::{Context, bail, ensure};
use tch::{Device, Kind, Tensor};
use unload_types::LeReader;

use crate::config::NetworkConfig;
use crate::device::Layout;
use crate::weights::{
    FORMAT, FORMAT_BF16, MAGIC, NamedTensor, PolicyWeights, all_in_bound, check_in_bound,
    check_layout, stored_view,
};

impl PolicyWeights {
    /// Parses [`PolicyWeights::to_bytes`] (or [`PolicyWeights::to_bytes_bf16`]) output
    /// and validates it.
    pub fn from_bytes(bytes: &[u8]) -> anyhow::Result<Self> {
        EncodedWeights::parse(bytes)?.to_policy_weights()
    }
}

/// [`PolicyWeights::encode`] output, parsed but not decoded: it borrows the values.
pub struct EncodedWeights<'a> {
    /// Learner update count when exported.
    pub version: u64,
    /// Shape of the network the tensors belong to.
    pub network: NetworkConfig,
    /// Bytes per value: 4 (fp32) or 2 (bf16).
    width: usize,
    /// The whole payload.
    bytes: &'a [u8],
    tensors: Vec<EncodedTensor<'a>>,
}

struct EncodedTensor<'a> {
    name: &'a str,
    shape: Vec<usize>,
    /// Where `values` start in the payload.
    offset: usize,
    values: &'a [u8],
}

impl<'a> EncodedWeights<'a> {
    /// Parses the header and the tensor table of `bytes` and checks them against the
    /// network it names; the values are not read yet.
    pub fn parse(bytes: &'a [u8]) -> anyhow::Result<Self> {
        Self::read(bytes).context("policy-weights blob")
    }

    fn read(bytes: &'a [u8]) -> anyhow::Result<Self> {
        let mut r = LeReader::new(bytes);
        ensure!(r.take(8)? == MAGIC, "bad magic");
        let format = r.u32()?;
        let width: usize = match format {
            FORMAT => 4,
            FORMAT_BF16 => 2,
            1 | 2 => bail!(
                "format {format}: weights from an older build, which stored convolutions \
                 row-major; this build reads {FORMAT} (fp32) and {FORMAT_BF16} (bf16): run \
                 one build on every role"
            ),
            _ => {
                bail!("format {format}, this build reads {FORMAT} (fp32) and {FORMAT_BF16} (bf16)")
            }
        };
        let version = r.u64()?;
        let mut network = NetworkConfig {
            critics: r.u64()? as usize,
            width_divisor: r.u64()? as usize,
            q_maps: 1,
            height_input: false,
        };
        network.validate()?;
        let count = r.u64()? as usize;
        ensure!(count <= 10_000, "it claims {count} tensors");
        let mut tensors = Vec::with_capacity(count);
        for _ in 0..count {
            let name_len = r.u64()? as usize;
            let name =
                std::str::from_utf8(r.take(name_len)?).context("tensor name is not UTF-8")?;
            let rank = r.u64()? as usize;
            ensure!(rank <= 8, "tensor {name} claims rank {rank}");
            let shape = (0..rank)
                .map(|_| Ok(r.u64()? as usize))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let len = shape
                .iter()
                .try_fold(width, |n, &d| n.checked_mul(d))
                .with_context(|| {
                    format!("tensor {name} claims shape {shape:?}: its size overflows")
                })?;
            let offset = r.position();
            let values = r.take(len)?;
            tensors.push(EncodedTensor {
                name,
                shape,
                offset,
                values,
            });
        }
        r.finish()?;
        // The format predates the Q maps and the height input: their number is the last
        // tensor's (the output bias) length, and the height is read where the first (the
        // stem's weight) takes 4 input channels; the layout check below holds both to
        // the whole network.
        if let Some(maps) = tensors
            .last()
            .and_then(|t| (t.shape.len() == 1).then(|| t.shape[0]))
        {
            network.q_maps = maps;
            network.validate()?;
        }
        network.height_input = tensors
            .first()
            .is_some_and(|t| t.shape.len() == 4 && t.shape[1] == 4);
        check_layout(
            network,
            tensors
                .iter()
                .map(|t| (t.name, t.shape.as_slice(), t.values.len() / width)),
        )?;
        Ok(Self {
            version,
            network,
            width,
            bytes,
            tensors,
        })
    }

    /// The values as plain fp32 data (NaN, inf and values beyond MAX_ABS_WEIGHT refused).
    pub fn to_policy_weights(&self) -> anyhow::Result<PolicyWeights> {
        let tensors = self
            .tensors
            .iter()
            .map(|t| {
                let mut data = vec![0f32; t.values.len() / self.width];
                decode(self.width, t.values, &mut data);
                check_in_bound(t.name, &data)?;
                Ok(NamedTensor {
                    name: t.name.to_string(),
                    shape: t.shape.clone(),
                    data,
                })
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(PolicyWeights {
            version: self.version,
            network: self.network,
            tensors,
        })
    }

    /// The values as new fp32 CPU tensors in parameter order, 4-d ones channels-last
    /// (NaN, inf and values beyond MAX_ABS_WEIGHT refused).
    pub fn to_tensors(&self) -> anyhow::Result<Vec<Tensor>> {
        let mut in_bound = true;
        let tensors = self
            .tensors
            .iter()
            .map(|t| {
                let n = (t.values.len() / self.width) as i64;
                let flat = Tensor::f_empty([n], (Kind::Float, Device::Cpu))?;
                let mut tensor = stored_view(&flat, &t.shape)?;
                in_bound &= self.write(t, &mut tensor, None)?;
                Ok(tensor)
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        if !in_bound {
            self.refuse_out_of_bound()?;
        }
        Ok(tensors)
    }

    /// Overwrites `params` (fp32 CPU tensors of these shapes, in parameter order,
    /// contiguous or channels-last) with the values, in one pass: each value is read
    /// once from the payload and written once into its place (a plain copy where the
    /// 4-d parameters are channels-last, as the payload is), and with `checksum` the
    /// payload's CRC32 is computed on the way and must match. Shapes and layouts are
    /// checked first; a NaN, an infinity, a value beyond `MAX_ABS_WEIGHT` or a checksum
    /// mismatch is found on the way, so
    /// on those errors `params` are partly written (write into a spare set).
    pub fn write_into(&self, params: &mut [Tensor], checksum: Option<u32>) -> anyhow::Result<()> {
        ensure!(
            params.len() == self.tensors.len(),
            "{} parameters for {} tensors",
            params.len(),
            self.tensors.len()
        );
        for (t, param) in self.tensors.iter().zip(params.iter()) {
            destination_layouts(t.name, &t.shape, param)?;
        }
        let mut hasher = checksum.map(|_| crc32fast::Hasher::new());
        let (mut in_bound, mut read) = (true, 0);
        for (t, param) in self.tensors.iter().zip(params.iter_mut()) {
            if let Some(hasher) = hasher.as_mut() {
                hasher.update(&self.bytes[read..t.offset]);
            }
            in_bound &= self.write(t, param, hasher.as_mut())?;
            read = t.offset + t.values.len();
        }
        if let (Some(mut hasher), Some(expected)) = (hasher, checksum) {
            hasher.update(&self.bytes[read..]);
            self.expect_checksum(hasher.finalize(), expected)?;
        }
        if !in_bound {
            self.refuse_out_of_bound()?;
        }
        Ok(())
    }

    /// An error when the payload's CRC32 is not `expected`.
    pub fn check_checksum(&self, expected: u32) -> anyhow::Result<()> {
        self.expect_checksum(crc32fast::hash(self.bytes), expected)
    }

    fn expect_checksum(&self, found: u32, expected: u32) -> anyhow::Result<()> {
        ensure!(
            found == expected,
            "weights version {} arrived corrupt: checksum {found:08x} instead of {expected:08x}",
            self.version
        );
        Ok(())
    }

    /// The error naming the first tensor that holds a NaN, an infinity or a value beyond
    /// `MAX_ABS_WEIGHT` (for a payload already found to hold one).
    fn refuse_out_of_bound(&self) -> anyhow::Result<()> {
        self.to_policy_weights().map(drop)
    }

    /// Writes the values of `t` into `tensor` (contiguous, or channels-last when
    /// 4-d), feeding their bytes to `hasher`; returns whether they were all within `MAX_ABS_WEIGHT`.
    fn write(
        &self,
        t: &EncodedTensor,
        tensor: &mut Tensor,
        mut hasher: Option<&mut crc32fast::Hasher>,
    ) -> anyhow::Result<bool> {
        let layouts = destination_layouts(t.name, &t.shape, tensor)?;
        let n = t.values.len() / self.width;
        if n == 0 {
            return Ok(true);
        }
        // SAFETY: `destination_layouts` checked that `tensor` is a dense fp32 CPU tensor
        // of `n` elements, so its storage holds `n` f32 from `data_ptr`; the caller
        // holds it mutably, and nothing reads it while it is written.
        let out = unsafe { std::slice::from_raw_parts_mut(tensor.data_ptr().cast::<f32>(), n) };
        // The payload's order: row-major, 4-d tensors channels-last.
        let in_order = if t.shape.len() == 4 {
            layouts.contains(&Layout::ChannelsLast)
        } else {
            layouts.contains(&Layout::RowMajor)
        };
        Ok(if !in_order {
            self.write_row_major(t, out, hasher)
        } else if self.width == 4 && cfg!(target_endian = "little") {
            copy_fp32(t.values, out, hasher)
        } else {
            if let Some(hasher) = hasher.as_mut() {
                hasher.update(t.values);
            }
            decode(self.width, t.values, out);
            all_in_bound(out)
        })
    }

    /// The values of a 4-d [O, I, H, W] tensor, stored [O, H, W, I], written row-major:
    /// per output channel, its HW x I block is decoded into a buffer (in cache),
    /// checked, and written transposed.
    fn write_row_major(
        &self,
        t: &EncodedTensor,
        out: &mut [f32],
        mut hasher: Option<&mut crc32fast::Hasher>,
    ) -> bool {
        let (inputs, spatial) = (t.shape[1], t.shape[2] * t.shape[3]);
        let block = inputs * spatial;
        let mut buffer = vec![0f32; block];
        let mut in_bound = true;
        for (dst, src) in out
            .chunks_exact_mut(block)
            .zip(t.values.chunks_exact(block * self.width))
        {
            if let Some(hasher) = hasher.as_mut() {
                hasher.update(src);
            }
            decode(self.width, src, &mut buffer);
            in_bound &= all_in_bound(&buffer);
            for (s, row) in buffer.chunks_exact(inputs).enumerate() {
                for (i, &v) in row.iter().enumerate() {
                    dst[i * spatial + s] = v;
                }
            }
        }
        in_bound
    }
}

/// Decodes little-endian fp32 (`width` 4) or bf16 (`width` 2) `bytes` into `out`.
fn decode(width: usize, bytes: &[u8], out: &mut [f32]) {
    if width == 2 {
        for (v, c) in out.iter_mut().zip(bytes.chunks_exact(2)) {
            *v = f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16);
        }
    } else {
        for (v, c) in out.iter_mut().zip(bytes.chunks_exact(4)) {
            *v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
    }
}

/// Copies little-endian fp32 `bytes` into `out` block by block, hashing and checking
/// each block while it is in cache; returns whether all values were within `MAX_ABS_WEIGHT`.
fn copy_fp32(bytes: &[u8], out: &mut [f32], mut hasher: Option<&mut crc32fast::Hasher>) -> bool {
    const BLOCK: usize = 4096;
    let mut in_bound = true;
    for (dst, src) in out.chunks_mut(BLOCK).zip(bytes.chunks(BLOCK * 4)) {
        if let Some(hasher) = hasher.as_mut() {
            hasher.update(src);
        }
        // SAFETY: `dst` holds `src.len() / 4` f32, i.e. `src.len()` bytes; the two
        // cannot overlap (one is the caller's payload, the other a tensor's storage).
        unsafe {
            std::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr().cast::<u8>(), src.len());
        }
        in_bound &= all_in_bound(dst);
    }
    in_bound
}

/// Checks that `tensor` can take values of `shape`: fp32 on the CPU, that shape, and
/// contiguous or (4-d) channels-last, as [`crate::Runtime`] places parameters; returns
/// the layouts its strides agree with.
fn destination_layouts(
    name: &str,
    shape: &[usize],
    tensor: &Tensor,
) -> anyhow::Result<Vec<Layout>> {
    let size: Vec<usize> = tensor.size().iter().map(|&d| d as usize).collect();
    ensure!(
        tensor.kind() == Kind::Float && tensor.device() == Device::Cpu && size == shape,
        "weights tensor {name} {shape:?} cannot go into a {:?} {:?} tensor {size:?}",
        tensor.kind(),
        tensor.device()
    );
    let layouts = Layout::of(tensor);
    ensure!(
        !layouts.is_empty(),
        "weights tensor {name}: a destination with strides {:?} is neither contiguous nor channels-last",
        tensor.stride()
    );
    Ok(layouts)
}
