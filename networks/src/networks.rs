//! The ResNet43-8s critics: one shared encoder and K decoders, each mapping a 64x64 RGB
//! image (with each pixel's height, where the config says so) to a 64x64 map of
//! Q-values per approach (one per pixel action).
//!
//! The network is a pure function of a flat, ordered list of parameter tensors
//! ([`Architecture::param_specs`]), so the same code runs the online network (fp32
//! masters or their bf16 copies, with gradients), the target network and the actors'
//! copy.

use anyhow::{Context, ensure};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Tensor;

use crate::config::NetworkConfig;
use crate::device::Runtime;

/// Side of the input image and of each Q map.
pub const SIDE: i64 = 64;

/// Name and shape of one parameter tensor.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamSpec {
    /// Dotted name, e.g. `decoder1.block3.conv2.weight`.
    pub name: String,
    /// `[out, in, k, k]` for weights, `[out]` for biases.
    pub shape: Vec<i64>,
}

impl ParamSpec {
    /// Number of scalars.
    pub fn numel(&self) -> usize {
        self.shape.iter().product::<i64>() as usize
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BlockKind {
    /// Main path with a strided first conv plus a conv1x1 shortcut.
    Conv,
    /// Main path plus the identity skip.
    Identity,
}

#[derive(Clone, Debug)]
struct Block {
    kind: BlockKind,
    in_channels: i64,
    filters: [i64; 3],
    stride: i64,
    final_relu: bool,
}

#[derive(Clone, Debug)]
enum Layer {
    /// conv3x3 input channels -> c, then ReLU.
    Stem(i64),
    Block(Block),
    /// x2 bilinear upsampling (half-pixel centres, as Keras' `UpSampling2D`).
    Upsample,
}

/// The layer structure of the critics for one [`NetworkConfig`].
#[derive(Clone, Debug)]
pub struct Architecture {
    config: NetworkConfig,
    encoder: Vec<Layer>,
    decoder: Vec<Layer>,
}

impl Architecture {
    /// The paper's ResNet43-8s with every width divided by `config.width_divisor`, with
    /// `config.q_maps` output channels (the paper's 1; one per approach).
    pub fn new(config: NetworkConfig) -> Self {
        let d = config.width_divisor as i64;
        let maps = config.q_maps as i64;
        let w = |c: i64| (c / d).max(1);
        let conv = |in_channels, c, stride, final_relu| {
            Layer::Block(Block {
                kind: BlockKind::Conv,
                in_channels,
                filters: c,
                stride,
                final_relu,
            })
        };
        let identity = |c: [i64; 3], final_relu| {
            Layer::Block(Block {
                kind: BlockKind::Identity,
                in_channels: c[2],
                filters: c,
                stride: 1,
                final_relu,
            })
        };
        let same = |c| [w(c); 3];
        let encoder = vec![
            Layer::Stem(w(64)),
            conv(w(64), same(64), 1, true),
            identity(same(64), true),
            conv(w(64), same(128), 2, true),
            identity(same(128), true),
            conv(w(128), same(256), 2, true),
            identity(same(256), true),
            conv(w(256), same(512), 2, true),
            identity(same(512), true),
        ];
        let decoder = vec![
            conv(w(512), same(256), 1, true),
            identity(same(256), true),
            Layer::Upsample,
            conv(w(256), same(128), 1, true),
            identity(same(128), true),
            Layer::Upsample,
            conv(w(128), same(64), 1, true),
            identity(same(64), true),
            Layer::Upsample,
            // As ravens' ResNet43_8s: conv_block and identity_block with filters
            // [16, 16, 1], no final ReLU (the identity block widens 1 -> 16 -> 16 -> 1).
            conv(w(64), [w(16), w(16), maps], 1, false),
            identity([w(16), w(16), maps], false),
        ];
        Self {
            config,
            encoder,
            decoder,
        }
    }

    /// The configuration this architecture was built from.
    pub fn config(&self) -> NetworkConfig {
        self.config
    }

    /// Every parameter in forward order: the encoder, then decoder 0, 1, ...
    pub fn param_specs(&self) -> Vec<ParamSpec> {
        let mut specs = Vec::new();
        let inputs = self.config.input_channels() as i64;
        layer_specs("encoder", &self.encoder, inputs, &mut specs);
        for k in 0..self.config.critics {
            layer_specs(&format!("decoder{k}"), &self.decoder, inputs, &mut specs);
        }
        specs
    }

    /// Number of trainable scalars, from the layer structure alone.
    pub fn param_count(&self) -> usize {
        self.param_specs().iter().map(ParamSpec::numel).sum()
    }

    /// Fresh fp32 CPU parameters: Xavier-uniform weights, zero biases, from `seed`.
    pub fn init_params(&self, seed: u64) -> Vec<Tensor> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.param_specs()
            .iter()
            .map(|spec| {
                if spec.shape.len() == 1 {
                    return Tensor::zeros(
                        spec.shape.as_slice(),
                        (tch::Kind::Float, tch::Device::Cpu),
                    );
                }
                let receptive = spec.shape[2] * spec.shape[3];
                let fan_in = spec.shape[1] * receptive;
                let fan_out = spec.shape[0] * receptive;
                let bound = (6.0 / (fan_in + fan_out) as f64).sqrt() as f32;
                let data: Vec<f32> = (0..spec.numel())
                    .map(|_| rng.random_range(-bound..=bound))
                    .collect();
                Tensor::from_slice(&data).view(spec.shape.as_slice())
            })
            .collect()
    }

    /// `n` HWC frames ([`unload_types::OBS_BYTES`] each) as this network's input on
    /// `runtime`: the channels it reads.
    pub fn input(&self, runtime: &Runtime, frames: &[u8], n: usize) -> anyhow::Result<Tensor> {
        runtime.images(frames, n, self.config.input_channels())
    }

    /// Maps `x` `[B, input channels, 64, 64]` (already scaled to x/255 - 0.5) to K Q maps
    /// `[B, q_maps * 4096]` (index = map * 4096 + row * 64 + col), in the kind of
    /// `params`.
    pub fn forward(&self, params: &[Tensor], x: &Tensor) -> anyhow::Result<Vec<Tensor>> {
        ensure!(
            params.len() == self.param_specs().len(),
            "network needs {} parameter tensors, got {}",
            self.param_specs().len(),
            params.len()
        );
        let mut cursor = Cursor { params, next: 0 };
        let features = run_layers(&self.encoder, x, &mut cursor).context("encoder forward")?;
        let batch = x.size()[0];
        (0..self.config.critics)
            .map(|k| {
                let map = run_layers(&self.decoder, &features, &mut cursor)
                    .with_context(|| format!("decoder {k} forward"))?;
                Ok(map.f_reshape([batch, self.config.q_maps as i64 * SIDE * SIDE])?)
            })
            .collect()
    }
}

fn conv_specs(
    prefix: &str,
    in_channels: i64,
    out_channels: i64,
    kernel: i64,
    out: &mut Vec<ParamSpec>,
) {
    out.push(ParamSpec {
        name: format!("{prefix}.weight"),
        shape: vec![out_channels, in_channels, kernel, kernel],
    });
    out.push(ParamSpec {
        name: format!("{prefix}.bias"),
        shape: vec![out_channels],
    });
}

/// The parameters of `layers`, whose stem reads `inputs` channels.
fn layer_specs(prefix: &str, layers: &[Layer], inputs: i64, out: &mut Vec<ParamSpec>) {
    let mut block_index = 0;
    for layer in layers {
        match layer {
            Layer::Stem(c) => conv_specs(&format!("{prefix}.stem"), inputs, *c, 3, out),
            Layer::Block(block) => {
                let p = format!("{prefix}.block{block_index}");
                let [c1, c2, c3] = block.filters;
                conv_specs(&format!("{p}.conv1"), block.in_channels, c1, 1, out);
                conv_specs(&format!("{p}.conv2"), c1, c2, 3, out);
                conv_specs(&format!("{p}.conv3"), c2, c3, 1, out);
                if block.kind == BlockKind::Conv {
                    conv_specs(&format!("{p}.shortcut"), block.in_channels, c3, 1, out);
                }
                block_index += 1;
            }
            Layer::Upsample => {}
        }
    }
}

/// Walks the flat parameter list in forward order.
struct Cursor<'a> {
    params: &'a [Tensor],
    next: usize,
}

impl Cursor<'_> {
    /// Next conv (weight, bias) applied to `x`, "same" padding.
    fn conv(&mut self, x: &Tensor, stride: i64) -> anyhow::Result<Tensor> {
        let weight = &self.params[self.next];
        let bias = &self.params[self.next + 1];
        self.next += 2;
        let pad = weight.size()[3] / 2;
        Ok(x.f_conv2d(weight, Some(bias), [stride, stride], [pad, pad], [1, 1], 1)?)
    }
}

fn run_layers(layers: &[Layer], x: &Tensor, cursor: &mut Cursor) -> anyhow::Result<Tensor> {
    let mut x = x.shallow_clone();
    for layer in layers {
        x = match layer {
            Layer::Stem(_) => cursor.conv(&x, 1)?.f_relu()?,
            Layer::Block(block) => {
                let main = cursor.conv(&x, block.stride)?.f_relu()?;
                let main = cursor.conv(&main, 1)?.f_relu()?;
                let main = cursor.conv(&main, 1)?;
                let skip = match block.kind {
                    BlockKind::Conv => cursor.conv(&x, block.stride)?,
                    BlockKind::Identity => x,
                };
                let sum = main.f_add(&skip)?;
                if block.final_relu { sum.f_relu()? } else { sum }
            }
            Layer::Upsample => {
                let size = x.size();
                x.f_upsample_bilinear2d([size[2] * 2, size[3] * 2], false, None, None)?
            }
        };
    }
    Ok(x)
}
