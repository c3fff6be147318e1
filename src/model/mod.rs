//! Membrane models. A model is one file that states its fields (components in
//! the Fourier basis), its quadratic operator as small per-q blocks, its kinetic
//! coefficients (through [`Kinetics`]) and its closed-form theory. Everything
//! else — integrators, observers, output — is shared.

pub mod director;
pub mod elastic_surface;
pub mod frey_nelson;
pub mod tethered;
pub mod two_sheet;

use crate::grid::ModeSet;
use crate::integrate::nonlinear::NonlinearForce;
use crate::kinetics::Kinetics;
use crate::linalg::Mat;
use crate::scene::{ModelKind, Scene};

/// A measured quantity: the sum over `pairs` (a, b) of <x_a x_b^*>/A (at equal
/// times for a spectrum, x_a at t and x_b at 0 for a time correlation), written
/// to HDF5 as `name`, `name_err`, `name_theory`.
#[derive(Clone, Debug)]
pub struct Channel {
    pub name: String,
    pub pairs: Vec<(usize, usize)>,
    pub doc: String,
}

impl Channel {
    pub fn single(name: &str, c: usize) -> Self {
        Channel {
            name: name.into(),
            pairs: vec![(c, c)],
            doc: String::new(),
        }
    }
}

/// A component eliminated adiabatically: not evolved, but drawn at each
/// observation from its equilibrium distribution given the evolved `source`:
/// x = gain(q) x_source + sqrt(var(q) A) z, with `law(q) = (gain, var)`.
pub struct Slaved {
    pub component: usize,
    pub source: usize,
    pub law: Box<dyn Fn(f64) -> (f64, f64) + Send + Sync>,
}

/// A group of components that couple at each q (a block of the linear operator).
#[derive(Clone, Debug)]
pub struct Block {
    /// Indices into [`Model::components`].
    pub components: Vec<usize>,
}

pub trait Model: Send + Sync {
    fn name(&self) -> &'static str;
    /// Names of the evolved components in the Fourier basis (e.g. "h").
    fn components(&self) -> &[&'static str];
    /// The coupled groups of evolved components. Every component is in exactly one
    /// block, or is slaved (see [`Model::slaved`]).
    fn blocks(&self) -> Vec<Block>;
    /// Thermal energy kT.
    fn kt(&self) -> f64;
    /// Energy matrix of block `b` at wave vector (qx, qy):
    /// H = (1/2A) sum_q x_q^dagger E(q) x_q. Must be symmetric positive definite for q != 0.
    fn energy(&self, b: usize, qx: f64, qy: f64) -> Mat;
    /// Mobility matrix Lambda of block `b` at (qx, qy): dx/dt = -Lambda E x + noise.
    fn mobility(&self, b: usize, qx: f64, qy: f64, kin: &Kinetics) -> Mat;
    /// Closed-form static spectrum <|x_c(q)|^2>/A of component `c`, written from
    /// the model's theory (not from [`Model::energy`]), so a test can compare the two.
    fn spectrum_theory(&self, c: usize, q: f64) -> f64;
    /// Components drawn from their conditional equilibrium instead of evolved.
    fn slaved(&self) -> Vec<Slaved> {
        vec![]
    }
    /// Static spectra the model measures; the first is the height, `S`.
    fn spectra(&self) -> Vec<Channel> {
        vec![Channel::single("S", 0)]
    }
    /// Time correlations the model measures; the first is the height's, `C`.
    fn correlations(&self) -> Vec<Channel> {
        vec![Channel::single("C", 0)]
    }
    /// Two components of one block whose 2x2 correlation matrix gives both
    /// eigen-rates of that block (measured as eigenvalues of C(t) C(0)^-1).
    fn eigen_pair(&self) -> Option<(usize, usize)> {
        None
    }
    /// Closed-form relaxation rates of block `b` at wave number q, ascending.
    fn rates_theory(&self, b: usize, q: f64, kin: &Kinetics) -> Vec<f64>;
    /// Closed-form time correlation <x_a(q,t) x_b^*(q,0)>/A.
    fn correlation_theory(&self, a: usize, b: usize, q: f64, t: f64, kin: &Kinetics) -> f64;
    /// Asymptotic height mean-square displacement <dh^2(t)> = prefactor * t^exponent
    /// of the infinite sheet, valid for 1/Gamma(q_max) << t << 1/Gamma(q_min), where
    /// the model knows it in closed form: `(prefactor, exponent)`.
    fn msd_asymptote(&self, _kin: &Kinetics) -> Option<(f64, f64)> {
        None
    }
    /// A force beyond the quadratic blocks (the tethered sheet's nonlinear strain):
    /// dx/dt = -Lambda (E x + N(x)) + noise. A model that declares one is stepped
    /// by the nonlinear integrators (`etd1`, `etd2`, `heun`, `mala`, `hmc`).
    fn nonlinear(&self, _ms: &ModeSet) -> Option<std::sync::Arc<dyn NonlinearForce>> {
        None
    }
    /// When the sampler steps only the height (fields slaved to it integrated out
    /// exactly), the full force whose non-height components N_c(h) give the
    /// slaved fields' conditional mean -N_c/E_c (they enter it linearly).
    fn slaved_given_height(&self, _ms: &ModeSet) -> Option<std::sync::Arc<dyn NonlinearForce>> {
        None
    }
    /// One-loop self-energy of the height at packed mode m (the correction to
    /// E_h(q) from the nonlinear coupling, first order in kT), for models whose
    /// rigidity renormalises: the spectrum observer then writes kappa_R.
    fn height_self_energy(&self, _ms: &ModeSet, _m: usize) -> Option<f64> {
        None
    }
    /// One line per fact `flicker check` should print about the model.
    fn describe(&self) -> Vec<String>;
}

/// The model a scene asks for.
pub fn from_scene(s: &Scene) -> Box<dyn Model> {
    match s.membrane.model {
        ModelKind::ElasticSurface => Box::new(elastic_surface::ElasticSurface::from_scene(s)),
        ModelKind::Director => Box::new(director::DirectorModel::from_scene(s)),
        ModelKind::TwoSheet => Box::new(two_sheet::TwoSheet::from_scene(s)),
        ModelKind::Tethered => Box::new(tethered::Tethered::from_scene(s)),
    }
}
