//! Small multilayer perceptrons on candle (CPU), initialised from a seed so a model reproduces
//! bit for bit, trained by mini-batch gradient descent, saved as safetensors.

use std::path::Path;

use candle_core::{D, DType, Device, Tensor};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW, SGD, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;

/// What the output layer is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Head {
    /// Logits of classes (cross-entropy; `predict` returns probabilities).
    Classes,
    /// Values in 0–1 through a sigmoid (squared loss): rig controllers.
    Unit,
}

/// How to train.
#[derive(Debug, Clone, Copy)]
pub struct Training {
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f64,
    /// Plain SGD (the paper's adaptation networks) or AdamW.
    pub sgd: bool,
}

/// A multilayer perceptron with ReLU hidden layers.
pub struct Mlp {
    layers: Vec<Linear>,
    pub varmap: VarMap,
    pub head: Head,
    pub inputs: usize,
    pub outputs: usize,
}

impl std::fmt::Debug for Mlp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mlp")
            .field("layers", &self.layers.len())
            .field("head", &self.head)
            .field("inputs", &self.inputs)
            .field("outputs", &self.outputs)
            .finish()
    }
}

/// Loss per epoch (mean over batches).
pub type LossCurve = Vec<f32>;

fn device() -> Device {
    Device::Cpu
}

impl Mlp {
    /// `sizes` = [inputs, hidden…, outputs]. Weights are uniform in ±sqrt(6 / fan_in) (He
    /// uniform), drawn from a ChaCha20 stream of `seed`, in layer order.
    pub fn new(sizes: &[usize], head: Head, seed: u64) -> candle_core::Result<Self> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device());
        let mut layers = vec![];
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        for (i, pair) in sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (pair[0], pair[1]);
            let layer = candle_nn::linear(fan_in, fan_out, vb.pp(format!("layer{i}")))?;
            let bound = (6.0 / fan_in as f64).sqrt() as f32;
            let weights: Vec<f32> = (0..fan_in * fan_out)
                .map(|_| rng.random_range(-bound..bound))
                .collect();
            let data = varmap
                .data()
                .lock()
                .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
            if let Some(w) = data.get(&format!("layer{i}.weight")) {
                w.set(&Tensor::from_vec(weights, (fan_out, fan_in), &device())?)?;
            }
            if let Some(b) = data.get(&format!("layer{i}.bias")) {
                b.set(&Tensor::zeros(fan_out, DType::F32, &device())?)?;
            }
            drop(data);
            layers.push(layer);
        }
        Ok(Self {
            layers,
            varmap,
            head,
            inputs: sizes[0],
            outputs: sizes[sizes.len() - 1],
        })
    }

    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(&h)?;
            if i + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        match self.head {
            Head::Classes => Ok(h),
            Head::Unit => candle_nn::ops::sigmoid(&h),
        }
    }

    /// Trains on rows `x` (n × inputs) with targets `y` (n × outputs for [`Head::Unit`], or
    /// class indices in the first column for [`Head::Classes`]). Batches are drawn in a seeded
    /// shuffled order each epoch.
    pub fn train(
        &mut self,
        x: &[Vec<f32>],
        y: &[Vec<f32>],
        training: Training,
        seed: u64,
    ) -> candle_core::Result<LossCurve> {
        let n = x.len();
        if n == 0 {
            return Ok(vec![]);
        }
        let xs = Tensor::from_vec(x.concat(), (n, self.inputs), &device())?;
        let ys = match self.head {
            Head::Unit => Tensor::from_vec(y.concat(), (n, self.outputs), &device())?,
            Head::Classes => Tensor::from_vec(
                y.iter().map(|r| r[0] as u32).collect::<Vec<_>>(),
                n,
                &device(),
            )?,
        };
        let vars = self.varmap.all_vars();
        let mut sgd = SGD::new(vars.clone(), training.learning_rate)?;
        let mut adam = AdamW::new(
            vars,
            ParamsAdamW {
                lr: training.learning_rate,
                weight_decay: 0.0,
                ..Default::default()
            },
        )?;
        let mut rng = ChaCha20Rng::seed_from_u64(seed);
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut curve = vec![];
        for _ in 0..training.epochs {
            for i in (1..n).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
            let mut total = 0.0;
            let mut batches = 0;
            for chunk in order.chunks(training.batch.max(1)) {
                let index = Tensor::from_vec(chunk.to_vec(), chunk.len(), &device())?;
                let bx = xs.index_select(&index, 0)?;
                let by = ys.index_select(&index, 0)?;
                let out = self.forward(&bx)?;
                let loss = match self.head {
                    // Squared error summed over outputs, averaged over the batch (so the
                    // learning rate does not shrink with the number of controllers).
                    Head::Unit => (out - &by)?.sqr()?.sum(1)?.mean(0)?,
                    Head::Classes => candle_nn::loss::cross_entropy(&out, &by)?,
                };
                if training.sgd {
                    sgd.backward_step(&loss)?;
                } else {
                    adam.backward_step(&loss)?;
                }
                total += loss.to_scalar::<f32>()?;
                batches += 1;
            }
            curve.push(total / batches as f32);
        }
        Ok(curve)
    }

    /// Outputs for rows of inputs: probabilities for [`Head::Classes`], values for [`Head::Unit`].
    pub fn predict(&self, x: &[Vec<f32>]) -> candle_core::Result<Vec<Vec<f32>>> {
        if x.is_empty() {
            return Ok(vec![]);
        }
        let xs = Tensor::from_vec(x.concat(), (x.len(), self.inputs), &device())?;
        let out = self.forward(&xs)?;
        let out = match self.head {
            Head::Classes => candle_nn::ops::softmax(&out, D::Minus1)?,
            Head::Unit => out,
        };
        out.to_vec2::<f32>()
    }

    pub fn save(&self, path: &Path) -> candle_core::Result<()> {
        self.varmap.save(path)
    }

    /// Every parameter, in name order (for reproducibility checks).
    pub fn parameters(&self) -> candle_core::Result<Vec<f32>> {
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        let mut out = vec![];
        for name in names {
            out.extend(data[name].as_tensor().flatten_all()?.to_vec1::<f32>()?);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_fall_and_training_reproduces_bit_for_bit() {
        let x: Vec<Vec<f32>> = (0..200)
            .map(|i| vec![(i % 20) as f32 / 20.0, (i / 20) as f32 / 10.0])
            .collect();
        let y: Vec<Vec<f32>> = x
            .iter()
            .map(|r| vec![r[0] * 0.5 + 0.2, 1.0 - r[1] * 0.5])
            .collect();
        let training = Training {
            epochs: 30,
            batch: 10,
            learning_rate: 0.01,
            sgd: false,
        };
        let mut a = Mlp::new(&[2, 16, 2], Head::Unit, 5).unwrap();
        let curve = a.train(&x, &y, training, 9).unwrap();
        assert!(curve[curve.len() - 1] < curve[0] * 0.5, "{curve:?}");
        let mut b = Mlp::new(&[2, 16, 2], Head::Unit, 5).unwrap();
        b.train(&x, &y, training, 9).unwrap();
        assert_eq!(a.parameters().unwrap(), b.parameters().unwrap());

        let labels: Vec<Vec<f32>> = x
            .iter()
            .map(|r| vec![if r[0] > 0.5 { 1.0 } else { 0.0 }])
            .collect();
        let mut c = Mlp::new(&[2, 8, 2], Head::Classes, 1).unwrap();
        let sgd = Training {
            epochs: 40,
            batch: 10,
            learning_rate: 0.1,
            sgd: true,
        };
        let curve = c.train(&x, &labels, sgd, 2).unwrap();
        assert!(curve[curve.len() - 1] < curve[0], "{curve:?}");
        let p = c.predict(&x[..2]).unwrap();
        assert!((p[0].iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
}
