//! Scene files: typed TOML, unknown keys rejected, every error located at file:line:column.
//!
//! A scene names its physical parameters with units in the key (`dx_m`, `end_time_s`), its
//! methods with enums (`kernel = "wendland_c2"`, `solver = "eisph"`), and lists fluid blocks,
//! walls and gauges. Vectors have `dimension` components, the last one vertical (a 2-D scene
//! is the x–z plane). Parsing and validation happen before anything is written.

use eisph_physics::KernelKind;
use eisph_physics::WallPressure;
use eisph_physics::stages::PressureGradient;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A user's mistake in a scene, located in its file.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    pub file: PathBuf,
    /// 1-based line and column of the offending key or value (0 when unknown).
    pub line: usize,
    pub column: usize,
    /// Dotted key path, e.g. `fluid_block[0].max_m`.
    pub key: String,
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // line 0: about the whole file (it could not be read), no position to give
        if self.line == 0 {
            write!(f, "{}: ", self.file.display())?;
        } else {
            write!(f, "{}:{}:{}: ", self.file.display(), self.line, self.column)?;
        }
        if !self.key.is_empty() {
            write!(f, "key `{}`: ", self.key)?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for SceneError {}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub simulation: Simulation,
    pub fluid: Fluid,
    #[serde(default)]
    pub pressure: Pressure,
    pub time_step: TimeStep,
    #[serde(default, rename = "fluid_block")]
    pub fluid_blocks: Vec<FluidBlock>,
    #[serde(default, rename = "wall")]
    pub walls: Vec<Wall>,
    #[serde(default, rename = "gauge")]
    pub gauges: Vec<Gauge>,
    /// Open boundaries: inlets and sinks ([`crate::inflow_spec`]).
    #[serde(default, rename = "inflow")]
    pub inflows: Vec<crate::inflow_spec::InflowSpec>,
    #[serde(default, rename = "outflow")]
    pub outflows: Vec<crate::inflow_spec::OutflowSpec>,
    /// Terrain, buildings and meshes, and the region water may occupy among them (3-D).
    #[serde(default)]
    pub site: Option<SiteSection>,
    #[serde(default)]
    pub parallel: Option<ParallelSection>,
    #[serde(default)]
    pub checks: Checks,
    /// Where the scene was read from (relative reference files resolve against it).
    #[serde(skip)]
    pub path: PathBuf,
}

/// What a run does when a check after a step finds something wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnFailure {
    /// Print a warning at the first occurrence, count them in `summary.json`, carry on.
    #[default]
    Warn,
    /// Stop the run with an error (exit 1) at the first occurrence.
    Error,
}

/// Checks after every step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Checks {
    /// A fluid particle through a wall (its centre past the wall particle layer).
    #[serde(default)]
    pub walls: OnFailure,
}

/// How to cut the plan over ranks (DESIGN §4): `columns` in x, then `pieces_per_column` in y
/// (3-D only; without `columns`, the split follows the number of ranks), and how the cut
/// follows the load (DESIGN §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParallelSection {
    pub columns: Option<usize>,
    #[serde(default = "one")]
    pub pieces_per_column: usize,
    #[serde(default)]
    pub balance: Balance,
    /// Steps between rebalances, and the window the measured times are averaged over.
    #[serde(default = "default_rebalance_every")]
    pub rebalance_every: u64,
}

impl Default for ParallelSection {
    fn default() -> Self {
        Self { columns: None, pieces_per_column: 1, balance: Balance::None, rebalance_every: default_rebalance_every() }
    }
}

fn one() -> usize {
    1
}

fn default_rebalance_every() -> u64 {
    50
}

impl Balance {
    /// The name a scene gives it.
    pub fn name(self) -> &'static str {
        match self {
            Balance::None => "none",
            Balance::ParticleCount => "particle_count",
            Balance::MeasuredTime => "measured_time",
            Balance::CostModel => "cost_model",
        }
    }
}

/// What moves the faces of the slice grid between steps (DESIGN §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum Balance {
    /// The initial cut stays.
    #[default]
    None,
    /// Equal owned particles per subdomain.
    ParticleCount,
    /// Equal measured busy time per step (the step's time less the time spent waiting
    /// for other ranks), the median over the window.
    MeasuredTime,
    /// Equal modelled cost (per particle by kind and neighbour count): no clocks, so the
    /// faces move the same way on every run.
    CostModel,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Simulation {
    pub dimension: usize,
    pub dx_m: f64,
    #[serde(default = "default_h_over_dx")]
    pub h_over_dx: f64,
    #[serde(default)]
    pub kernel: KernelKind,
    pub end_time_s: f64,
    pub output_interval_s: f64,
    /// Gauges are sampled this often (default: at every output).
    #[serde(default)]
    pub gauge_interval_s: Option<f64>,
    #[serde(default)]
    pub initial_pressure: InitialPressure,
    /// Write HDF5 snapshots at the output interval (gauges are always written).
    #[serde(default = "yes")]
    pub snapshots: bool,
    /// When wall and dummy particles are made: all at the start, or tile by tile as the
    /// water comes near (DESIGN §7; the fluid's state is the same bit for bit).
    #[serde(default)]
    pub walls: WallsMode,
}

/// `simulation.walls`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallsMode {
    #[default]
    Eager,
    Lazy,
}

impl WallsMode {
    pub fn name(self) -> &'static str {
        match self {
            WallsMode::Eager => "eager",
            WallsMode::Lazy => "lazy",
        }
    }
}

/// `[site]`: a 3-D site of terrain, buildings and meshes. Water lives inside the box
/// `min_m`–`max_m`: beside and below it is solid (the site is closed at its sides), above
/// it is air.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteSection {
    pub min_m: Vec<f64>,
    pub max_m: Vec<f64>,
    #[serde(default)]
    pub terrain: Option<TerrainSection>,
    #[serde(default, rename = "building")]
    pub buildings: Vec<eisph_geometry::building::BuildingSpec>,
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<MeshSection>,
}

/// `[site.terrain]`: an ESRI ASCII grid of ground heights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainSection {
    pub file: PathBuf,
    /// Added to the grid's positions and heights.
    #[serde(default)]
    pub offset_m: Option<Vec<f64>>,
}

/// `[[site.mesh]]`: a closed triangle mesh (STL, binary or ASCII), x' = scale·x + offset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshSection {
    pub file: PathBuf,
    #[serde(default = "unit_scale")]
    pub scale: f64,
    #[serde(default)]
    pub offset_m: Option<Vec<f64>>,
}

fn unit_scale() -> f64 {
    1.0
}

fn default_h_over_dx() -> f64 {
    1.4
}

fn yes() -> bool {
    true
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InitialPressure {
    /// ρ0 g (surface − z) below each fluid block's surface, with the gravity of t = 0.
    #[default]
    Hydrostatic,
    Zero,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    pub density_kg_m3: f64,
    pub viscosity_m2_s: f64,
    pub gravity_m_s2: f64,
    /// Settling time over which gravity is ramped in (0: full gravity from t = 0).
    #[serde(default)]
    pub gravity_ramp_s: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PressureSolver {
    /// K explicit sweeps per step ([O17]).
    #[default]
    Eisph,
    /// The same stabilised Poisson equation solved to `tolerance` every step ([A12]),
    /// Jacobi-preconditioned BiCGStab on the matrix-free operator.
    Isph,
    /// Weakly compressible: Tait equation of state, δ-SPH density diffusion.
    Wcsph,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NegativePressure {
    #[default]
    Clamp,
    Allow,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pressure {
    #[serde(default)]
    pub solver: PressureSolver,
    #[serde(default)]
    pub wall: WallPressure,
    /// θ, extrapolated walls: the share of a fluid particle's velocity normal to a wall
    /// that the wall pressure takes away per step.
    #[serde(default = "default_wall_damping")]
    pub wall_damping: f64,
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// eisph: K sweeps per step, or with `sweep_tolerance` the most a step may take.
    #[serde(default = "default_sweeps")]
    pub sweeps: usize,
    /// eisph: sweep until a sweep's largest |Δp| is at most this share of the largest |p|
    /// (up to `sweeps`; `eisph_physics::sweeps`). None: always `sweeps`.
    #[serde(default)]
    pub sweep_tolerance: Option<f64>,
    #[serde(default)]
    pub negative_pressure: NegativePressure,
    #[serde(default = "yes")]
    pub lattice_normalisation: bool,
    #[serde(default = "yes")]
    pub ghost_surface: bool,
    /// eisph, isph: A of the particle shift δr = −A h |u| Δt ∇C (Lind et al. 2012;
    /// tangential only at the free surface, `eisph_physics::shifting`); 0: no shifting.
    #[serde(default)]
    pub shifting: f64,
    /// eisph, isph: the largest shift of one step over dx.
    #[serde(default = "default_shifting_max")]
    pub shifting_max_over_dx: f64,
    /// eisph, isph: B of the surface row's spacing shift (`eisph_physics::shifting`): its
    /// pairs closer than dx part along the surface at B times the interior's rate; 0: the
    /// surface row is not shifted.
    #[serde(default)]
    pub shifting_surface: f64,
    /// eisph, isph: the pressure gradient's form in the correction
    /// (`eisph_physics::correction`): "symmetric" (default) or "corrected".
    #[serde(default)]
    pub gradient: PressureGradient,
    /// eisph, isph: δ of the density error's diffusion in the source term
    /// (`eisph_physics::stages`): the α term takes (1 − δ) of a particle's own ρ0 − ⟨ρ⟩ and δ
    /// of its neighbours' mean; 0: off.
    #[serde(default)]
    pub density_error_diffusion: f64,
    /// eisph: neighbour passes of a step at K = 1 (`eisph_physics::fused`): 3 (default:
    /// density + predict, source term + first sweep, correction) or 2 (density, source term
    /// and first sweep in one pass, the viscous term in the correction).
    #[serde(default = "default_passes")]
    pub passes: u32,
    /// isph: relative residual ‖r‖/‖b‖ at which the solve stops.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// isph: iteration cap of one solve.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// wcsph: numerical sound speed c0 (default 10 √(2 g H), H the fluid's height).
    #[serde(default)]
    pub sound_speed_m_s: Option<f64>,
    /// wcsph: δ of the Molteni & Colagrossi density diffusion.
    #[serde(default = "default_delta")]
    pub density_diffusion: f64,
    /// wcsph: Monaghan artificial viscosity α.
    #[serde(default = "default_artificial_viscosity")]
    pub artificial_viscosity: f64,
    /// wcsph: acoustic Courant number, Δt ≤ C h / (c0 + |u|max).
    #[serde(default = "default_acoustic_cfl")]
    pub acoustic_cfl: f64,
}

fn default_shifting_max() -> f64 {
    0.2
}

fn default_tolerance() -> f64 {
    1.0e-6
}

/// The fewest BiCGStab iterations an ISPH solve may be capped at.
pub const MIN_ISPH_ITERATIONS: usize = 10;

fn default_max_iterations() -> usize {
    1000
}

fn default_delta() -> f64 {
    0.1
}

fn default_artificial_viscosity() -> f64 {
    0.01
}

fn default_acoustic_cfl() -> f64 {
    0.2
}

fn default_wall_damping() -> f64 {
    0.1
}

fn default_alpha() -> f64 {
    2.0e-5
}

fn default_beta() -> f64 {
    0.95
}

fn default_sweeps() -> usize {
    1
}

fn default_passes() -> u32 {
    3
}

impl Default for Pressure {
    fn default() -> Self {
        Self {
            solver: PressureSolver::default(),
            wall: WallPressure::default(),
            wall_damping: default_wall_damping(),
            alpha: default_alpha(),
            beta: default_beta(),
            sweeps: default_sweeps(),
            sweep_tolerance: None,
            negative_pressure: NegativePressure::default(),
            lattice_normalisation: true,
            ghost_surface: true,
            shifting: 0.0,
            shifting_max_over_dx: default_shifting_max(),
            shifting_surface: 0.0,
            gradient: PressureGradient::default(),
            density_error_diffusion: 0.0,
            passes: default_passes(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            sound_speed_m_s: None,
            density_diffusion: default_delta(),
            artificial_viscosity: default_artificial_viscosity(),
            acoustic_cfl: default_acoustic_cfl(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum TimeStep {
    Fixed {
        dt_s: f64,
    },
    Adaptive {
        #[serde(default = "default_cfl")]
        cfl: f64,
        #[serde(default = "default_viscous")]
        viscous: f64,
        #[serde(default = "default_force")]
        force: f64,
        max_s: f64,
    },
}

/// The adaptive time step's (cfl, viscous, force) when a scene gives none.
pub fn adaptive_defaults() -> (f64, f64, f64) {
    (default_cfl(), default_viscous(), default_force())
}

fn default_cfl() -> f64 {
    0.05
}

fn default_viscous() -> f64 {
    0.125
}

fn default_force() -> f64 {
    0.25
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    pub min_m: Vec<f64>,
    pub max_m: Vec<f64>,
    /// Free-surface height for the hydrostatic initial pressure (default: the block top).
    #[serde(default)]
    pub surface_m: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallKind {
    /// Bottom and side walls around the box, open at the top.
    Tank,
    /// A solid box standing on the floor.
    Obstacle,
    /// 2-D: a solid polygon (`vertices_m`), e.g. a plane beach.
    Polygon,
    /// A wave maker: a paddle box standing on the floor of a tank, spanning its width, that
    /// moves along +x by its `motion` (made like an obstacle, at least twice the boundary
    /// thickness from back to front).
    Piston,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    #[serde(rename = "type")]
    pub kind: WallKind,
    /// Boxes (tank, obstacle): the inner faces of a tank, the faces of an obstacle.
    #[serde(default)]
    pub min_m: Vec<f64>,
    #[serde(default)]
    pub max_m: Vec<f64>,
    /// Polygon: its corners [x, z] in order, at least 3.
    #[serde(default)]
    pub vertices_m: Vec<Vec<f64>>,
    /// Pistons: how the paddle moves.
    #[serde(default)]
    pub motion: Option<WallMotion>,
}

/// `wall.motion`: a piston's prescribed displacement along +x.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum WallMotion {
    /// Goring's (1978) solitary wave of height `height_m` in still water `depth_m` deep
    /// ([`eisph_physics::piston`]), from `start_s` on.
    Solitary {
        height_m: f64,
        depth_m: f64,
        #[serde(default)]
        start_s: f64,
    },
}

impl WallMotion {
    /// The paddle's motion under gravity `g`.
    pub fn piston(&self, g: f64) -> eisph_physics::piston::PistonMotion {
        match *self {
            WallMotion::Solitary { height_m, depth_m, start_s } => {
                eisph_physics::piston::PistonMotion::solitary(height_m, depth_m, g, start_s)
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GaugeKind {
    /// Elevation of the free surface over a horizontal position (the bed when dry).
    WaterLevel,
    /// Surface elevation minus the bed over a horizontal position, 0 when dry.
    FlowDepth,
    /// Fluid velocity interpolated at a point.
    Velocity,
    /// Pressure interpolated at a point, or averaged over a sensor's face.
    Pressure,
    /// Force of the fluid on the wall and dummy particles inside a box.
    Force,
    /// Highest fluid elevation reached so far over a plan range, and the shoreline.
    Runup,
    /// Flow depth on a plan grid: inundated area over time, maximum depth map at the end.
    Inundation,
    /// Largest x of any fluid particle.
    Front,
}

impl GaugeKind {
    pub fn name(self) -> &'static str {
        match self {
            GaugeKind::WaterLevel => "water_level",
            GaugeKind::FlowDepth => "flow_depth",
            GaugeKind::Velocity => "velocity",
            GaugeKind::Pressure => "pressure",
            GaugeKind::Force => "force",
            GaugeKind::Runup => "runup",
            GaugeKind::Inundation => "inundation",
            GaugeKind::Front => "front",
        }
    }
}

/// A `[[gauge]]`. Which keys a kind takes is checked in [`Scene::validate`]; a key that
/// the kind does not use is an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gauge {
    #[serde(rename = "type")]
    pub kind: GaugeKind,
    pub name: String,
    /// Water level, flow depth: horizontal position (1 value in 2-D, 2 in 3-D); pressure,
    /// velocity: a point.
    #[serde(default)]
    pub position_m: Vec<f64>,
    /// Front: count only fluid below this height; flow depth: the ceiling of the search.
    #[serde(default)]
    pub max_height_m: Option<f64>,
    /// Water level (optional), flow depth (required): z of the ground at the position.
    #[serde(default)]
    pub bed_m: Option<f64>,
    /// Pressure: diameter of the transducer's face (needs `normal`).
    #[serde(default)]
    pub sensor_diameter_m: Option<f64>,
    /// Pressure: unit normal of the sensor's face, from the wall into the fluid.
    #[serde(default)]
    pub normal: Option<Vec<f64>>,
    /// Force: the box holding the structure's wall and dummy particles (`dimension`
    /// values); run-up, inundation: the plan box (1 value in 2-D, 2 in 3-D).
    #[serde(default)]
    pub min_m: Option<Vec<f64>>,
    #[serde(default)]
    pub max_m: Option<Vec<f64>>,
    /// Run-up: also write the shoreline, the largest x of the fluid in the range.
    #[serde(default)]
    pub shoreline: bool,
    /// Inundation: edge of the plan grid's cells.
    #[serde(default)]
    pub cell_m: Option<f64>,
    /// Inundation: a cell counts as inundated when deeper than this (default 0.05 m).
    #[serde(default)]
    pub min_depth_m: Option<f64>,
    /// Pressure, force, velocity: what a row holds (default [`Gauge::sampling`]).
    #[serde(default)]
    pub sampling: Option<Sampling>,
    #[serde(default)]
    pub reference: Option<Reference>,
}

/// What a gauge's row holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// The value at the row's time.
    Instant,
    /// The mean over a gauge interval centred on the row (the row at t ≈ k Δ: the steps
    /// that end in ((k − ½) Δ, (k + ½) Δ]), each step's value weighted by its Δt: what an
    /// integrating transducer read at the gauge interval reports, without its lag. A
    /// single step's spike then counts for its Δt, not for the whole interval it happened
    /// to be sampled in.
    Mean,
}

impl Gauge {
    /// Inundation threshold depth.
    pub fn min_depth(&self) -> f64 {
        self.min_depth_m.unwrap_or(0.05)
    }

    /// What the gauge's rows hold: the value at the row's time unless the scene says
    /// `mean`.
    pub fn sampling(&self) -> Sampling {
        self.sampling.unwrap_or(Sampling::Instant)
    }
}

/// Reference data a gauge is plotted (and, in tests, checked) against.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// Path relative to the scene file.
    pub file: PathBuf,
    pub format: ReferenceFormat,
    /// Set of a front table, column of a CSV or data file, key of a TrixiParticles JSON.
    pub series: String,
    /// Column holding time in a CSV file (default `time`).
    #[serde(default)]
    pub time_column: Option<String>,
    /// Label of the reference in plots.
    pub label: String,
    /// How the reference's axes relate to the gauge's SI values.
    #[serde(default)]
    pub scaling: Scaling,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceFormat {
    /// `set T Z` rows (the Martin & Moyce / Koshizuka & Oka table).
    FrontTable,
    /// Header row, comma separated.
    Csv,
    /// TrixiParticles validation JSON (`time` and `values` per key).
    TrixiJson,
    /// SPHERIC Test 2 measured data.
    SphericTest2,
}

/// Nondimensionalisation of a reference: its time is t √(g / time_length_m) and its value
/// is value / value_length_m for lengths, value / (ρ0 g value_length_m) for pressures. No
/// entry means the reference is in SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Scaling {
    #[serde(default)]
    pub time_length_m: Option<f64>,
    #[serde(default)]
    pub value_length_m: Option<f64>,
    /// Subtracted from the gauge's value before scaling (e.g. the tank wall position).
    #[serde(default)]
    pub value_origin: f64,
}

/// A failed check, before it is located in the file.
struct Invalid {
    key: String,
    message: String,
}

fn invalid(key: impl Into<String>, message: impl Into<String>) -> Invalid {
    Invalid { key: key.into(), message: message.into() }
}

impl Scene {
    /// Reads, parses and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        Self::parse(&Self::read(path)?, path)
    }

    /// The text of a scene file, or an error naming it.
    pub fn read(path: &Path) -> Result<String, SceneError> {
        std::fs::read_to_string(path).map_err(|e| SceneError {
            file: path.to_path_buf(),
            line: 0,
            column: 0,
            key: String::new(),
            message: format!("cannot read the scene: {e}"),
        })
    }

    /// Parses and validates scene text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map(|s| line_column(text, s.start)).unwrap_or((0, 0));
            SceneError {
                file: path.to_path_buf(),
                line,
                column,
                key: e.span().map(|s| key_at(text, s.start)).unwrap_or_default(),
                message: e.message().trim().to_string(),
            }
        })?;
        scene.path = path.to_path_buf();
        scene.validate().map_err(|inv| {
            let (line, column) = locate(text, &inv.key).map(|s| line_column(text, s.start)).unwrap_or((0, 0));
            SceneError { file: path.to_path_buf(), line, column, key: inv.key, message: inv.message }
        })?;
        Ok(scene)
    }

    /// Resolves a path given in the scene relative to the scene file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() { p.to_path_buf() } else { self.path.parent().unwrap_or(Path::new(".")).join(p) }
    }

    fn validate(&self) -> Result<(), Invalid> {
        let s = &self.simulation;
        let d = s.dimension;
        if d != 2 && d != 3 {
            return Err(invalid("simulation.dimension", format!("must be 2 or 3, not {d}")));
        }
        positive("simulation.dx_m", s.dx_m)?;
        positive("simulation.h_over_dx", s.h_over_dx)?;
        if !(1.0..=3.0).contains(&s.h_over_dx) {
            return Err(invalid("simulation.h_over_dx", format!("{} is outside 1 … 3", s.h_over_dx)));
        }
        positive("simulation.end_time_s", s.end_time_s)?;
        positive("simulation.output_interval_s", s.output_interval_s)?;
        if let Some(g) = s.gauge_interval_s {
            positive("simulation.gauge_interval_s", g)?;
        }
        positive("fluid.density_kg_m3", self.fluid.density_kg_m3)?;
        non_negative("fluid.viscosity_m2_s", self.fluid.viscosity_m2_s)?;
        non_negative("fluid.gravity_m_s2", self.fluid.gravity_m_s2)?;
        non_negative("fluid.gravity_ramp_s", self.fluid.gravity_ramp_s)?;
        let p = &self.pressure;
        non_negative("pressure.alpha", p.alpha)?;
        if !(0.0..=1.0).contains(&p.alpha) {
            return Err(invalid("pressure.alpha", format!("{} is outside 0 … 1", p.alpha)));
        }
        if !(0.0..=1.0).contains(&p.wall_damping) {
            return Err(invalid(
                "pressure.wall_damping",
                format!("{} is outside 0 … 1 (a share of the normal velocity)", p.wall_damping),
            ));
        }
        if !(0.0..1.0).contains(&p.beta) {
            return Err(invalid("pressure.beta", format!("{} is outside 0 … 1 (a fraction of ρ0)", p.beta)));
        }
        if p.sweeps == 0 {
            return Err(invalid("pressure.sweeps", "must be at least 1"));
        }
        non_negative("pressure.shifting", p.shifting)?;
        non_negative("pressure.shifting_surface", p.shifting_surface)?;
        if p.shifting_surface > 0.0 && p.shifting == 0.0 {
            return Err(invalid("pressure.shifting_surface", "needs pressure.shifting > 0 (it scales the shift's D)"));
        }
        if p.shifting > 0.0 && p.solver == PressureSolver::Wcsph {
            return Err(invalid("pressure.shifting", "applies to eisph and isph (wcsph has δ-SPH diffusion)"));
        }
        if p.gradient != PressureGradient::Symmetric && p.solver == PressureSolver::Wcsph {
            return Err(invalid("pressure.gradient", "applies to eisph and isph (wcsph keeps its symmetric gradient)"));
        }
        if !(0.0..=1.0).contains(&p.density_error_diffusion) {
            return Err(invalid(
                "pressure.density_error_diffusion",
                format!("{} is outside 0 … 1 (the neighbours' share of the density error)", p.density_error_diffusion),
            ));
        }
        if p.density_error_diffusion > 0.0 && p.solver == PressureSolver::Wcsph {
            return Err(invalid(
                "pressure.density_error_diffusion",
                "applies to eisph and isph (wcsph has density_diffusion, δ-SPH)",
            ));
        }
        if !(p.passes == 2 || p.passes == 3) {
            return Err(invalid("pressure.passes", format!("{} is not 2 or 3 (neighbour passes a step)", p.passes)));
        }
        if p.passes == 2 && p.solver != PressureSolver::Eisph {
            return Err(invalid("pressure.passes", "2 applies to solver = \"eisph\" (isph and wcsph take their own)"));
        }
        if p.passes == 2 && p.density_error_diffusion > 0.0 {
            return Err(invalid(
                "pressure.passes",
                "2 needs density_error_diffusion = 0 (the diffusion reads the neighbours' ⟨ρ⟩ of the step's first pass)",
            ));
        }
        if !(p.shifting_max_over_dx > 0.0 && p.shifting_max_over_dx <= 0.5) {
            return Err(invalid(
                "pressure.shifting_max_over_dx",
                format!("{} is outside 0 … 0.5 (a fraction of dx per step)", p.shifting_max_over_dx),
            ));
        }
        if let Some(t) = p.sweep_tolerance {
            if p.solver != PressureSolver::Eisph {
                return Err(invalid(
                    "pressure.sweep_tolerance",
                    "only solver = \"eisph\" sweeps (isph stops at pressure.tolerance)",
                ));
            }
            if !(t > 0.0 && t < 1.0) {
                return Err(invalid(
                    "pressure.sweep_tolerance",
                    format!("{t} is outside 0 … 1, both excluded (a sweep's largest |Δp| over the largest |p|)"),
                ));
            }
        }
        if !(p.tolerance > 0.0 && p.tolerance < 1.0) {
            return Err(invalid(
                "pressure.tolerance",
                format!("{} is outside 0 … 1 (a relative residual)", p.tolerance),
            ));
        }
        if p.max_iterations < MIN_ISPH_ITERATIONS {
            return Err(invalid(
                "pressure.max_iterations",
                format!(
                    "{} is below {MIN_ISPH_ITERATIONS}: a few BiCGStab iterations leave the pressure far from solved \
                     (a solve to 1e-6 takes tens to hundreds); few sweeps per step is solver = \"eisph\"",
                    p.max_iterations
                ),
            ));
        }
        if let Some(c) = p.sound_speed_m_s {
            positive("pressure.sound_speed_m_s", c)?;
        }
        non_negative("pressure.density_diffusion", p.density_diffusion)?;
        non_negative("pressure.artificial_viscosity", p.artificial_viscosity)?;
        positive("pressure.acoustic_cfl", p.acoustic_cfl)?;
        match &self.time_step {
            TimeStep::Fixed { dt_s } => positive("time_step.dt_s", *dt_s)?,
            TimeStep::Adaptive { cfl, viscous, force, max_s } => {
                positive("time_step.cfl", *cfl)?;
                positive("time_step.viscous", *viscous)?;
                positive("time_step.force", *force)?;
                positive("time_step.max_s", *max_s)?;
            }
        }
        if self.fluid_blocks.is_empty() {
            return Err(invalid("fluid_block", "a scene needs at least one [[fluid_block]]"));
        }
        for (i, b) in self.fluid_blocks.iter().enumerate() {
            check_box(&format!("fluid_block[{i}]"), &b.min_m, &b.max_m, d)?;
        }
        for (i, w) in self.walls.iter().enumerate() {
            if w.kind == WallKind::Polygon {
                check_polygon(i, w, d)?;
            } else {
                check_box(&format!("wall[{i}]"), &w.min_m, &w.max_m, d)?;
                if !w.vertices_m.is_empty() {
                    return Err(invalid(format!("wall[{i}].vertices_m"), "only a polygon wall has vertices"));
                }
            }
            self.check_piston(i, w)?;
        }
        if let Some(site) = &self.site {
            if d != 3 {
                return Err(invalid(
                    "site",
                    "terrain, buildings and meshes need a 3-D scene (simulation.dimension = 3)",
                ));
            }
            check_box("site", &site.min_m, &site.max_m, d)?;
            if let Some(i) = self.walls.iter().position(|w| w.kind == WallKind::Tank) {
                return Err(invalid(
                    format!("wall[{i}].type"),
                    "a scene with a [site] has no tank: the site box is the basin (solid beside and below it)",
                ));
            }
            if let Some(t) = &site.terrain {
                self.exists("site.terrain.file", &t.file)?;
                offset("site.terrain.offset_m", &t.offset_m)?;
            }
            for (i, m) in site.meshes.iter().enumerate() {
                self.exists(&format!("site.mesh[{i}].file"), &m.file)?;
                positive(&format!("site.mesh[{i}].scale"), m.scale)?;
                offset(&format!("site.mesh[{i}].offset_m"), &m.offset_m)?;
            }
        }
        if let Some(par) = &self.parallel {
            if par.columns == Some(0) {
                return Err(invalid("parallel.columns", "must be at least 1"));
            }
            if par.rebalance_every == 0 {
                return Err(invalid("parallel.rebalance_every", "must be at least 1 step"));
            }
            if par.pieces_per_column == 0 || (d == 2 && par.pieces_per_column != 1) {
                return Err(invalid(
                    "parallel.pieces_per_column",
                    "must be 1 in 2-D (only x is cut) and at least 1 in 3-D",
                ));
            }
        }
        let eisph = self.pressure.solver == PressureSolver::Eisph;
        crate::inflow_spec::validate(&self.inflows, &self.outflows, d, eisph, &|p| self.resolve(p))
            .map_err(|(key, message)| Invalid { key, message })?;
        let mut names = std::collections::HashSet::new();
        for (i, g) in self.gauges.iter().enumerate() {
            let key = |k: &str| format!("gauge[{i}].{k}");
            if g.name.is_empty() || !g.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(invalid(
                    key("name"),
                    "must be non-empty letters, digits, `_` or `-` (it names a CSV column and a file)",
                ));
            }
            if !names.insert(g.name.as_str()) {
                return Err(invalid(key("name"), format!("`{}` is used by two gauges", g.name)));
            }
            check_gauge(g, d, &key)?;
            if let Some(r) = &g.reference {
                let file = self.resolve(&r.file);
                if !file.is_file() {
                    return Err(invalid(key("reference.file"), format!("{} does not exist", file.display())));
                }
                if let Some(l) = r.scaling.time_length_m {
                    positive(&key("reference.scaling.time_length_m"), l)?;
                }
                if let Some(l) = r.scaling.value_length_m {
                    positive(&key("reference.scaling.value_length_m"), l)?;
                }
            }
        }
        Ok(())
    }
}

/// The keys of one gauge against its kind: the ones it needs are there with the right
/// number of finite values, the ones it does not use are absent.
fn check_gauge(g: &Gauge, d: usize, key: &dyn Fn(&str) -> String) -> Result<(), Invalid> {
    use GaugeKind as K;
    let kind = g.kind.name();
    let name = &g.name;
    let err = |k: &str, m: String| invalid(key(k), format!("gauge `{name}` ({kind}): {m}"));
    let plan = matches!(g.kind, K::Runup | K::Inundation);
    let want = match g.kind {
        K::WaterLevel | K::FlowDepth => d - 1,
        K::Pressure | K::Velocity => d,
        K::Force | K::Runup | K::Inundation | K::Front => 0,
    };
    if g.position_m.len() != want {
        return Err(err("position_m", format!("needs {want} coordinates in {d}-D, found {}", g.position_m.len())));
    }
    if !g.position_m.iter().all(|x| x.is_finite()) {
        return Err(err("position_m", "must hold finite numbers".into()));
    }
    let uses = |k: &str| match k {
        "max_height_m" => matches!(g.kind, K::Front | K::FlowDepth),
        "bed_m" => matches!(g.kind, K::WaterLevel | K::FlowDepth),
        "sensor_diameter_m" | "normal" => g.kind == K::Pressure,
        "min_m" | "max_m" => matches!(g.kind, K::Force | K::Runup | K::Inundation),
        "shoreline" => g.kind == K::Runup,
        "sampling" => matches!(g.kind, K::Pressure | K::Force | K::Velocity),
        _ => g.kind == K::Inundation,
    };
    let given = [
        ("max_height_m", g.max_height_m.is_some()),
        ("bed_m", g.bed_m.is_some()),
        ("sensor_diameter_m", g.sensor_diameter_m.is_some()),
        ("normal", g.normal.is_some()),
        ("min_m", g.min_m.is_some()),
        ("max_m", g.max_m.is_some()),
        ("shoreline", g.shoreline),
        ("cell_m", g.cell_m.is_some()),
        ("min_depth_m", g.min_depth_m.is_some()),
        ("sampling", g.sampling.is_some()),
    ];
    if let Some((k, _)) = given.iter().find(|(k, set)| *set && !uses(k)) {
        return Err(err(k, format!("a {kind} gauge does not take `{k}`")));
    }
    for (k, v) in [("max_height_m", g.max_height_m), ("bed_m", g.bed_m)] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(err(k, "must be a finite number".into()));
        }
    }
    if g.kind == K::FlowDepth {
        let Some(bed) = g.bed_m else {
            return Err(err("bed_m", "needs `bed_m`, the z of the ground at the position".into()));
        };
        if let Some(top) = g.max_height_m.filter(|t| *t <= bed) {
            return Err(err("max_height_m", format!("{top} is not above bed_m = {bed}")));
        }
    }
    if let Some(dia) = g.sensor_diameter_m {
        if !(dia.is_finite() && dia > 0.0) {
            return Err(err("sensor_diameter_m", format!("must be a positive number, not {dia}")));
        }
        if g.normal.is_none() {
            return Err(err("sensor_diameter_m", "needs `normal`, the face's unit normal into the fluid".into()));
        }
    }
    if let Some(n) = &g.normal {
        let len = n.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n.len() != d || !(len - 1.0).abs().le(&1e-6) {
            return Err(err("normal", format!("must be a unit vector of {d} components, found {n:?}")));
        }
    }
    if uses("min_m") {
        let n = if plan { d - 1 } else { d };
        let what = if plan { "plan " } else { "" };
        let (Some(lo), Some(hi)) = (&g.min_m, &g.max_m) else {
            let k = if g.min_m.is_none() { "min_m" } else { "max_m" };
            return Err(err(k, format!("needs `min_m` and `max_m`, the {what}box ({n} values each)")));
        };
        for (k, v) in [("min_m", lo), ("max_m", hi)] {
            if v.len() != n || !v.iter().all(|x| x.is_finite()) {
                return Err(err(k, format!("needs {n} finite values (the {what}box in {d}-D), found {v:?}")));
            }
        }
        if let Some(a) = (0..n).find(|&a| lo[a] >= hi[a]) {
            return Err(err("max_m", format!("max_m[{a}] = {} is not above min_m[{a}] = {}", hi[a], lo[a])));
        }
    }
    if g.kind == K::Inundation {
        let Some(cell) = g.cell_m else {
            return Err(err("cell_m", "needs `cell_m`, the edge of the plan grid's cells".into()));
        };
        if !(cell.is_finite() && cell > 0.0) {
            return Err(err("cell_m", format!("must be a positive number, not {cell}")));
        }
        let (lo, hi) = (g.min_m.as_deref().unwrap_or(&[]), g.max_m.as_deref().unwrap_or(&[]));
        let cells: f64 = lo.iter().zip(hi).map(|(a, b)| ((b - a) / cell).ceil()).product();
        if cells > 4.0e6 {
            return Err(err("cell_m", format!("makes {cells} cells; at most 4 million")));
        }
        if let Some(m) = g.min_depth_m.filter(|m| !(m.is_finite() && *m >= 0.0)) {
            return Err(err("min_depth_m", format!("must be ≥ 0, not {m}")));
        }
    }
    Ok(())
}

impl Scene {
    /// A piston has a motion (and only a piston), a wave the method makes, the EISPH
    /// solver with extrapolated walls (the stages that take a wall's motion), and a tank
    /// whose floor it stands on and whose width it spans over its whole stroke.
    fn check_piston(&self, i: usize, w: &Wall) -> Result<(), Invalid> {
        let key = |k: &str| format!("wall[{i}].{k}");
        let motion = match (w.kind, &w.motion) {
            (WallKind::Piston, Some(m)) => m,
            (WallKind::Piston, None) => return Err(invalid(key("type"), "a piston needs a `motion`")),
            (_, Some(_)) => return Err(invalid(key("motion"), "only a `type = \"piston\"` wall moves")),
            (_, None) => return Ok(()),
        };
        let WallMotion::Solitary { height_m, depth_m, start_s } = *motion;
        positive(&key("motion.height_m"), height_m)?;
        positive(&key("motion.depth_m"), depth_m)?;
        non_negative(&key("motion.start_s"), start_s)?;
        if height_m > 0.6 * depth_m {
            return Err(invalid(
                key("motion.height_m"),
                format!(
                    "H/d = {:.3} is above 0.6: Goring's piston makes no steady solitary wave that high",
                    height_m / depth_m
                ),
            ));
        }
        if self.pressure.solver != PressureSolver::Eisph || self.pressure.wall != WallPressure::Extrapolated {
            return Err(invalid(
                key("type"),
                "a piston needs pressure.solver = \"eisph\" with pressure.wall = \"extrapolated\" (the stages that take a wall's motion)",
            ));
        }
        let d = self.simulation.dimension;
        let stroke = motion.piston(self.fluid.gravity_m_s2).stroke();
        let fits = |t: &Wall| {
            let width =
                (1..d - 1).all(|k| (w.min_m[k] - t.min_m[k]).abs() < 1e-9 && (w.max_m[k] - t.max_m[k]).abs() < 1e-9);
            t.kind == WallKind::Tank
                && w.min_m[0] >= t.min_m[0]
                && w.max_m[0] + stroke <= t.max_m[0]
                && (w.min_m[d - 1] - t.min_m[d - 1]).abs() < 1e-9
                && width
        };
        if !self.walls.iter().any(fits) {
            return Err(invalid(
                key("min_m"),
                format!(
                    "a piston stands on a tank's floor (min_m[{}] = the tank's), spans its width{} and stays inside it over its stroke of {stroke:.4} m (max_m[0] + stroke ≤ the tank's max_m[0])",
                    d - 1,
                    if d == 3 { " (min_m[1], max_m[1] = the tank's)" } else { "" },
                ),
            ));
        }
        Ok(())
    }

    fn exists(&self, key: &str, file: &Path) -> Result<(), Invalid> {
        let f = self.resolve(file);
        if f.is_file() { Ok(()) } else { Err(invalid(key, format!("{} does not exist", f.display()))) }
    }

    /// An error found after parsing (setup: geometry read from other files, checks that
    /// need the resolution), located at `key` in the scene file.
    pub fn error_at(&self, key: &str, message: impl Into<String>) -> SceneError {
        let text = std::fs::read_to_string(&self.path).unwrap_or_default();
        let (line, column) = locate(&text, key).map(|s| line_column(&text, s.start)).unwrap_or((0, 0));
        SceneError { file: self.path.clone(), line, column, key: key.to_string(), message: message.into() }
    }
}

fn offset(key: &str, v: &Option<Vec<f64>>) -> Result<(), Invalid> {
    match v {
        Some(v) if v.len() != 3 => Err(invalid(key, format!("needs 3 coordinates, found {}", v.len()))),
        Some(v) => finite_all(key, v),
        None => Ok(()),
    }
}

fn positive(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(invalid(key, format!("must be a positive number, not {v}"))) }
}

fn non_negative(key: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(invalid(key, format!("must be ≥ 0, not {v}"))) }
}

fn finite_all(key: &str, v: &[f64]) -> Result<(), Invalid> {
    if v.iter().all(|x| x.is_finite()) { Ok(()) } else { Err(invalid(key, "must hold finite numbers")) }
}

/// A polygon wall: 2-D, at least 3 finite corners, no box keys, a non-zero area and no
/// two edges crossing.
fn check_polygon(i: usize, w: &Wall, d: usize) -> Result<(), Invalid> {
    let key = |k: &str| format!("wall[{i}].{k}");
    if d != 2 {
        return Err(invalid(key("type"), "a polygon wall is 2-D (3-D solids are a [site]'s meshes and terrain)"));
    }
    if !w.min_m.is_empty() || !w.max_m.is_empty() {
        return Err(invalid(key("min_m"), "a polygon wall has vertices_m, not min_m/max_m"));
    }
    let v = &w.vertices_m;
    if v.len() < 3 {
        return Err(invalid(key("vertices_m"), format!("needs at least 3 corners, found {}", v.len())));
    }
    if let Some(c) = v.iter().position(|c| c.len() != 2 || !c.iter().all(|x| x.is_finite())) {
        return Err(invalid(key("vertices_m"), format!("corner {c} must be two finite numbers [x, z]")));
    }
    let area: f64 = (0..v.len())
        .map(|k| {
            let (a, b) = (&v[k], &v[(k + 1) % v.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    if area.abs() < 1e-12 {
        return Err(invalid(key("vertices_m"), "the polygon has no area"));
    }
    let n = v.len();
    let cross = |o: &[f64], a: &[f64], b: &[f64]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    for e in 0..n {
        for f in e + 2..n {
            if e == 0 && f == n - 1 {
                continue; // adjacent through the closing edge
            }
            let (p, q, r, s) = (&v[e], &v[(e + 1) % n], &v[f], &v[(f + 1) % n]);
            let (d1, d2, d3, d4) = (cross(p, q, r), cross(p, q, s), cross(r, s, p), cross(r, s, q));
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                return Err(invalid(
                    key("vertices_m"),
                    format!("edges {e} and {f} cross: the polygon intersects itself"),
                ));
            }
        }
    }
    Ok(())
}

fn check_box(prefix: &str, min: &[f64], max: &[f64], d: usize) -> Result<(), Invalid> {
    for (k, v) in [("min_m", min), ("max_m", max)] {
        if v.len() != d {
            return Err(invalid(
                format!("{prefix}.{k}"),
                format!("needs {d} coordinates in a {d}-D scene, found {}", v.len()),
            ));
        }
        finite_all(&format!("{prefix}.{k}"), v)?;
    }
    for a in 0..d {
        if min[a] >= max[a] {
            return Err(invalid(
                format!("{prefix}.max_m"),
                format!("max_m[{a}] = {} is not above min_m[{a}] = {}", max[a], min[a]),
            ));
        }
    }
    Ok(())
}

/// 1-based line and column of byte offset `at`.
pub fn line_column(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(at, |n| at - n - 1) + 1;
    (line, column)
}

/// The dotted key whose line holds byte `at`: the table header above it (`[[gauge]]`
/// counted as `gauge[k]`) and the key before the line's `=`; empty where there is none.
fn key_at(text: &str, at: usize) -> String {
    let at = at.min(text.len());
    let line_start = text[..at].rfind('\n').map_or(0, |n| n + 1);
    let line_end = text[at..].find('\n').map_or(text.len(), |n| at + n);
    let line = &text[line_start..line_end];
    let key = line.split_once('=').map(|(k, _)| k.trim().trim_matches('"').to_string()).unwrap_or_default();
    let mut table = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    for l in text[..line_start].lines().map(str::trim) {
        if let Some(name) = l.strip_prefix("[[").and_then(|r| r.split_once("]]")).map(|(n, _)| n.trim()) {
            let k = match counts.iter_mut().find(|(n, _)| n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    counts.push((name.to_string(), 0));
                    0
                }
            };
            table = format!("{name}[{k}]");
        } else if let Some(name) = l.strip_prefix('[').and_then(|r| r.split_once(']')).map(|(n, _)| n.trim()) {
            table = name.to_string();
        }
    }
    match (table.is_empty(), key.is_empty()) {
        (_, true) => table,
        (true, false) => key,
        (false, false) => format!("{table}.{key}"),
    }
}

/// Byte span of a dotted key path (`gauge[2].reference.file`) in the TOML text: the value
/// of the deepest key that exists.
fn locate(text: &str, key: &str) -> Option<Range<usize>> {
    use toml_edit::{Item, Table, Value};
    #[derive(Clone, Copy)]
    enum Node<'a> {
        Table(&'a Table),
        Item(&'a Item),
        Value(&'a Value),
    }
    let doc = toml_edit::Document::parse(text.to_string()).ok()?;
    let mut node = Node::Table(doc.as_table());
    let mut span = None;
    for seg in key.split(['.', '[']).filter(|s| !s.is_empty()) {
        let index = seg.strip_suffix(']').and_then(|i| i.parse::<usize>().ok());
        let next = match (node, index) {
            (Node::Table(t), None) | (Node::Item(Item::Table(t)), None) => t.get(seg).map(Node::Item),
            (Node::Item(Item::ArrayOfTables(a)), Some(i)) => a.get(i).map(Node::Table),
            (Node::Item(Item::Value(Value::InlineTable(t))), None) | (Node::Value(Value::InlineTable(t)), None) => {
                t.get(seg).map(Node::Value)
            }
            (Node::Item(Item::Value(Value::Array(a))), Some(i)) | (Node::Value(Value::Array(a)), Some(i)) => {
                a.get(i).map(Node::Value)
            }
            _ => None,
        };
        let Some(next) = next else { break };
        let here = match next {
            Node::Table(t) => t.span(),
            Node::Item(i) => i.span(),
            Node::Value(v) => v.span(),
        };
        span = here.or(span);
        node = next;
    }
    span
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
[simulation]
dimension = 2
dx_m = 0.01
end_time_s = 0.1
output_interval_s = 0.01

[fluid]
density_kg_m3 = 1000.0
viscosity_m2_s = 1.0e-6
gravity_m_s2 = 9.81

[time_step]
mode = "fixed"
dt_s = 1.0e-4

[[fluid_block]]
min_m = [0.0, 0.0]
max_m = [0.1, 0.2]

[[wall]]
type = "tank"
min_m = [0.0, 0.0]
max_m = [0.4, 0.3]
"#;

    fn parse(text: &str) -> Result<Scene, SceneError> {
        Scene::parse(text, Path::new("scene.toml"))
    }

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let s = parse(MINIMAL).unwrap();
        assert_eq!(s.simulation.h_over_dx, 1.4);
        assert_eq!(s.pressure.sweeps, 1);
        assert_eq!(s.walls[0].kind, WallKind::Tank);
    }

    #[test]
    fn unknown_key_is_located() {
        let text = MINIMAL.replace("dx_m = 0.01", "dx_m = 0.01\nspacing = 3");
        let e = parse(&text).unwrap_err();
        assert_eq!((e.line, e.file.as_path()), (5, Path::new("scene.toml")), "{e}");
        assert!(e.message.contains("spacing"), "{e}");
    }

    #[test]
    fn invalid_value_is_located_at_its_key() {
        let text = MINIMAL.replace("max_m = [0.1, 0.2]", "max_m = [0.1, -0.2]");
        let e = parse(&text).unwrap_err();
        assert_eq!(e.key, "fluid_block[0].max_m");
        assert_eq!(e.line, 19, "{e}");
        let text = MINIMAL.replace("dx_m = 0.01", "dx_m = -0.01");
        let e = parse(&text).unwrap_err();
        assert_eq!((e.key.as_str(), e.line, e.column), ("simulation.dx_m", 4, 8), "{e}");
    }

    #[test]
    fn wrong_vector_length_and_enum_are_errors() {
        let text =
            MINIMAL.replace("min_m = [0.0, 0.0]\nmax_m = [0.4, 0.3]", "min_m = [0.0, 0.0, 0.0]\nmax_m = [0.4, 0.3]");
        let e = parse(&text).unwrap_err();
        assert_eq!(e.key, "wall[0].min_m", "{e}");
        let text = MINIMAL.replace("type = \"tank\"", "type = \"bucket\"");
        let e = parse(&text).unwrap_err();
        assert!(e.message.contains("bucket"), "{e}");
        assert_eq!(e.line, 22, "{e}");
    }

    #[test]
    fn gauge_keys_are_checked_against_their_kind() {
        let with = |gauge: &str| parse(&format!("{MINIMAL}\n[[gauge]]\n{gauge}\n")).map(|_| ()).unwrap_err();
        for (gauge, key, says) in [
            ("type = \"flow_depth\"\nname = \"d1\"\nposition_m = [0.2]", "gauge[0].bed_m", "needs `bed_m`"),
            (
                "type = \"velocity\"\nname = \"v\"\nposition_m = [0.2, 0.1]\nbed_m = 0.0",
                "gauge[0].bed_m",
                "does not take",
            ),
            (
                "type = \"pressure\"\nname = \"P1\"\nposition_m = [0.2, 0.1]\nsensor_diameter_m = 0.01",
                "gauge[0].sensor_diameter_m",
                "needs `normal`",
            ),
            (
                "type = \"pressure\"\nname = \"P1\"\nposition_m = [0.2, 0.1]\nnormal = [1.0, 1.0]",
                "gauge[0].normal",
                "unit vector",
            ),
            ("type = \"force\"\nname = \"F\"\nmin_m = [0.0, 0.0]", "gauge[0].max_m", "needs `min_m` and `max_m`"),
            ("type = \"force\"\nname = \"F\"\nmin_m = [0.0]\nmax_m = [1.0]", "gauge[0].min_m", "2 finite values"),
            ("type = \"runup\"\nname = \"R\"\nmin_m = [0.5]\nmax_m = [0.1]", "gauge[0].max_m", "not above"),
            ("type = \"inundation\"\nname = \"I\"\nmin_m = [0.0]\nmax_m = [0.4]", "gauge[0].cell_m", "needs `cell_m`"),
            (
                "type = \"inundation\"\nname = \"I\"\nmin_m = [0.0]\nmax_m = [0.4]\ncell_m = 0.1\nmin_depth_m = -1.0",
                "gauge[0].min_depth_m",
                "≥ 0",
            ),
            ("type = \"front\"\nname = \"f\"\nshoreline = true", "gauge[0].shoreline", "does not take"),
            (
                "type = \"water_level\"\nname = \"h\"\nposition_m = [0.2]\nsampling = \"mean\"",
                "gauge[0].sampling",
                "does not take",
            ),
        ] {
            let e = with(gauge);
            assert_eq!(e.key, key, "{gauge}: {e}");
            let name = gauge.split('"').nth(3).unwrap();
            assert!(e.message.contains(says) && e.message.contains(&format!("`{name}`")), "{e}");
            assert!(e.line > 25, "located in the gauge: {e}");
        }
        let ok = format!(
            "{MINIMAL}\n[[gauge]]\ntype = \"pressure\"\nname = \"P\"\nposition_m = [0.0, 0.1]\nsensor_diameter_m = 0.01\nnormal = [1.0, 0.0]\nsampling = \"mean\"\n"
        );
        assert!(parse(&ok).is_ok());
    }

    #[test]
    fn sweep_tolerance_is_a_share_below_one_and_for_eisph_only() {
        let with = |keys: &str| parse(&format!("{MINIMAL}\n[pressure]\n{keys}\n"));
        let s = with("sweeps = 16\nsweep_tolerance = 1e-3").unwrap();
        assert_eq!((s.pressure.sweeps, s.pressure.sweep_tolerance), (16, Some(1e-3)));
        assert_eq!(with("sweeps = 4").unwrap().pressure.sweep_tolerance, None);
        for (keys, says) in [
            ("sweep_tolerance = 0.0", "outside 0 … 1"),
            ("sweep_tolerance = -1e-3", "outside 0 … 1"),
            ("sweep_tolerance = 1.5", "outside 0 … 1"),
            ("sweep_tolerance = nan", "outside 0 … 1"),
            ("solver = \"isph\"\nsweep_tolerance = 1e-3", "only solver = \"eisph\""),
        ] {
            let e = with(keys).unwrap_err();
            assert_eq!(e.key, "pressure.sweep_tolerance", "{keys}: {e}");
            assert!(e.message.contains(says), "{keys}: {e}");
            assert!(e.line > 25, "located in [pressure]: {e}");
        }
    }

    #[test]
    fn line_column_counts_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }
}
