//! Named parameters and where their first values come from. Every network's initial weights
//! are drawn from the agent's seed in one fixed order ([`DRAW_ORDER`], so a seed gives the same
//! weights whatever order the parts are built in), into [`InitialWeights`]; each part then
//! takes its networks by name through a prefixed [`Vb`], the way candle-transformers' blocks
//! take theirs from a VarBuilder: `Actor::new(vb.pp("actor"), &mut params)`. A layer's shape is
//! read from the stored tensor, so an architecture is written once, in its [`NetSpec`].

use std::collections::HashMap;

use candle_core::{Device, Result, Tensor, Var};

use crate::rng::Rng;

/// Named trainable variables, in creation order (the checkpoint's keys; one store per
/// optimiser).
#[derive(Default)]
pub struct Params {
    pub named: Vec<(String, Var)>,
}

impl Params {
    pub fn vars(&self) -> Vec<Var> {
        self.named.iter().map(|(_, v)| v.clone()).collect()
    }
    /// A new variable `name` holding `value`.
    pub fn add(&mut self, name: String, value: &Tensor) -> Result<Var> {
        let v = Var::from_tensor(value)?;
        self.named.push((name, v.clone()));
        Ok(v)
    }
}

/// One network's shape: `members` independent MLPs of layer sizes `sizes` ([in, hidden.., out]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetSpec {
    pub name: &'static str,
    pub members: usize,
    pub sizes: Vec<usize>,
}

/// The order in which the networks' initial weights are drawn from the seed: the order the
/// agent has always drawn them in (its checkpoints and results depend on it). Target networks
/// are drawn too (their draws keep the stream's positions) and then set to their sources.
pub const DRAW_ORDER: [&str; 10] = [
    "model",
    "actor",
    "actor_target",
    "reward_critics",
    "cost_critics",
    "short_critics",
    "reward_target",
    "cost_target",
    "short_target",
    "short_actor",
];

/// Every network's first weights by full name (`actor.l0.weight`, ...).
pub struct InitialWeights {
    tensors: HashMap<String, Tensor>,
    dev: Device,
}

impl InitialWeights {
    /// Draws `nets` in [`DRAW_ORDER`] (then any others in the given order): per network, per
    /// layer, the weights [M, in, out] then the biases [M, 1, out], each
    /// U(-1/sqrt(in), 1/sqrt(in)) (PyTorch's default).
    pub fn draw(nets: &[NetSpec], rng: &mut Rng, dev: &Device) -> Result<Self> {
        let rank = |n: &NetSpec| DRAW_ORDER.iter().position(|d| *d == n.name).unwrap_or(DRAW_ORDER.len());
        let mut ordered: Vec<&NetSpec> = nets.iter().collect();
        ordered.sort_by_key(|n| rank(n));
        let mut tensors = HashMap::new();
        for net in ordered {
            for (i, w) in net.sizes.windows(2).enumerate() {
                let (m, din, dout) = (net.members, w[0], w[1]);
                let bound = 1.0 / (din as f32).sqrt();
                let weight: Vec<f32> = (0..m * din * dout).map(|_| rng.symmetric() * bound).collect();
                let bias: Vec<f32> = (0..m * dout).map(|_| rng.symmetric() * bound).collect();
                tensors.insert(format!("{}.l{i}.weight", net.name), Tensor::from_vec(weight, (m, din, dout), dev)?);
                tensors.insert(format!("{}.l{i}.bias", net.name), Tensor::from_vec(bias, (m, 1, dout), dev)?);
            }
        }
        Ok(InitialWeights { tensors, dev: dev.clone() })
    }

    /// The root of the names.
    pub fn vb(&self) -> Vb<'_> {
        Vb { init: self, prefix: String::new() }
    }
}

/// A view of [`InitialWeights`] under a name prefix.
#[derive(Clone)]
pub struct Vb<'a> {
    init: &'a InitialWeights,
    prefix: String,
}

impl<'a> Vb<'a> {
    /// The view one level down: `vb.pp("actor").path("l0")` is `actor.l0`.
    pub fn pp(&self, name: &str) -> Vb<'a> {
        Vb { init: self.init, prefix: self.path(name) }
    }
    pub fn path(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }
    pub fn device(&self) -> &'a Device {
        &self.init.dev
    }
    /// Is there a drawn tensor `name` here?
    pub fn contains(&self, name: &str) -> bool {
        self.init.tensors.contains_key(&self.path(name))
    }
    /// The drawn tensor `name` as a new trainable variable, recorded in `params`.
    pub fn var(&self, name: &str, params: &mut Params) -> Result<Var> {
        let path = self.path(name);
        let t = self
            .init
            .tensors
            .get(&path)
            .ok_or_else(|| candle_core::Error::Msg(format!("no initial weights drawn for '{path}'")))?;
        params.add(path, t)
    }
    /// A new trainable scalar `name` holding `value` (parameters that are not drawn).
    pub fn scalar(&self, name: &str, value: f32, params: &mut Params) -> Result<Var> {
        params.add(self.path(name), &Tensor::new(value, &self.init.dev)?)
    }
}
