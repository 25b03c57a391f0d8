"""The scene schema: every key a YAML scene may hold, its type, unit, default and range.

The schema is strict: unknown keys, wrong types and out-of-range values are errors. Checks
that need several keys at once (vector lengths against ``dim``, names that must exist,
geometry) live in ``validate.py`` so that they can name the dotted key they concern.
"""
from __future__ import annotations

from typing import Annotated, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field

Vector = list[float]
AXES = ("x", "y", "z")


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, allow_inf_nan=False)


# --------------------------------------------------------------------------- domain
class Periodic(Strict):
    axis: Literal["x", "y", "z"] = Field(
        description="Axis along which the domain is periodic; its period is the domain length on that axis.")
    shift: Optional[Vector] = Field(
        None,
        description="[m] Offset added to a particle that leaves through the max face and re-enters at the "
        "min face (one entry per axis, zero along `axis`), e.g. [0, 0.2] for a channel that "
        "drops 0.2 m per period. Null means no shift.")


class Domain(Strict):
    min: Vector = Field(description="[m] Lower corner of the region fluid may occupy.")
    max: Vector = Field(description="[m] Upper corner of the region fluid may occupy; a fluid particle more "
                        "than h outside this box stops the run as unstable.")
    periodic: list[Periodic] = Field(default_factory=list, description="Periodic axes (link cells wrap).")


# --------------------------------------------------------------------------- phases
class Phase(Strict):
    name: str = Field(description="Phase name, referred to by fluid blocks; `mass_<name>` in diagnostics.")
    rho0: float = Field(gt=0, description="[kg/m^3] Rest density; particle mass = rho0 dx^dim.")
    mu: float = Field(ge=0, description="[Pa s] Dynamic viscosity.")
    gamma: float = Field(7.0, gt=0, description="Tait exponent (Eq. 10-11); B = rho0 c0^2 / gamma.")
    density_band: Optional[list[float]] = Field(
        None, min_length=2, max_length=2, description="Allowed rho/rho0 for this phase (null: "
        "numerics.guard.density_band). With one sound speed, trapped air under a water column compresses "
        "far more than real air does.")


# --------------------------------------------------------------------------- solids
WallCondition = Literal["no_slip", "free_slip"]


class SolidBase(Strict):
    name: Optional[str] = Field(None, description="Label used in messages.")
    condition: WallCondition = Field("no_slip", description="Wall condition for the viscous term.")
    velocity: Optional[Vector] = Field(
        None, description="[m/s] Velocity of the solid's surface in its own plane: a sliding wall (the moving "
        "plate of Couette flow, the lid of a driven cavity, a belt), whose particles stay where they are. It "
        "enters the continuity sum and the artificial viscosity as the wall particles' velocity and the no-slip "
        "mirror as 2 u_w - v_f (Adami, Hu and Adams 2012). Box and tank solids only, no-slip only, and only along "
        "axes on which the solid has no face the fluid meets: a box must span the domain along every axis it "
        "moves along, a tank must be open on both sides of it. Null: at rest (compiled out when no solid "
        "moves).")


class BoxSolid(SolidBase):
    type: Literal["box"]
    min: Vector = Field(description="[m] Lower corner of the solid box.")
    size: Vector = Field(description="[m] Edge lengths of the solid box.")


class TankSolid(SolidBase):
    type: Literal["tank"]
    min: Vector = Field(description="[m] Lower corner of the tank's inside.")
    size: Vector = Field(description="[m] Inside dimensions of the tank; walls are built outside this box. Its "
                         "walls lie within the domain (with the inflow and outflow regions), but for a lid above it, "
                         "which the fluid reaches rising, if at all.")
    open: list[Literal["x-", "x+", "y-", "y+", "z-", "z+"]] = Field(
        default_factory=list, description="Sides of the tank without a wall, e.g. [y+] for an open top.")


class PolygonSolid(SolidBase):
    type: Literal["polygon"]
    vertices: list[Vector] = Field(min_length=3, description="[m] Corners of a 2D solid polygon, in order.")


class StepsSolid(SolidBase):
    """A 2D stepped chute falling towards +x: a flat top, ``count`` steps, a flat bottom."""

    type: Literal["steps"]
    origin: Vector = Field(description="[m] Edge of the first step: the downstream end of the top flat.")
    step_height: float = Field(gt=0, description="[m] Riser height s.")
    step_length: Optional[float] = Field(None, gt=0, description="[m] Tread length l (or give slope_deg).")
    slope_deg: Optional[float] = Field(None, gt=0, lt=90, description="[deg] Chute slope; l = s / tan(slope).")
    count: int = Field(ge=1, le=100, description="Number of risers; the first is at origin.")
    upstream: float = Field(0.0, ge=0, description="[m] Length of the flat top before the first riser.")
    downstream: float = Field(0.0, ge=0, description="[m] Length of the flat after the last riser.")


Solid = Annotated[Union[BoxSolid, TankSolid, PolygonSolid, StepsSolid], Field(discriminator="type")]
SOLID_TYPES = ("box", "tank", "polygon", "steps")


# --------------------------------------------------------------------------- boundary regions
class Inflow(Strict):
    """Upstream region whose particles are set by the boundary condition (paper, Fig. 1)."""

    min: Vector = Field(description="[m] Lower corner of the inflow region (its floor is a solid), upstream of the "
                        "domain: its +x face at or before domain.min.")
    size: Vector = Field(description="[m] Edge lengths; the flow enters the main region through its +x face.")
    depth: float = Field(gt=0, description="[m] Water depth above the region's floor; above it, air (if "
                         "air_phase is set) up to the region's top.")
    velocity: float = Field(gt=0, description="[m/s] Mean inflow speed U along +x.")
    profile: Optional[str] = Field(
        None, description="Velocity profile u(y) as an expression of y (height above the region's floor), "
        "d (depth) and U, e.g. 'U*(8/7)*(y/d)**(1/7)'; null: uniform U. Air rows move at the surface speed u(d). "
        "It must be positive above y = 0 up to d.")
    water_phase: str = Field(description="Phase injected below the depth.")
    air_phase: Optional[str] = Field(None, description="Phase injected above the depth (null: none).")


class Outflow(Strict):
    """Downstream region: particles keep the velocity they entered with and are deleted at its end."""

    min: Vector = Field(description="[m] Lower corner of the outflow region, downstream of the domain: at or after "
                        "domain.max along x.")
    size: Vector = Field(description="[m] Edge lengths; particles that leave through its +x face are deleted. "
                         "Only the x-range acts: every fluid particle past min.x becomes an outflow particle, "
                         "whatever its height (the height sizes the domain the region adds), and one that moves "
                         "back upstream of min.x (a backflow) is fluid again.")
    velocity: Literal["keep", "extrapolate"] = Field(
        "keep", description="keep: a particle moves on with the velocity it entered with (the paper's rule; "
        "right for supercritical outflow); extrapolate: within 2h of the outlet plane it takes the velocity "
        "and pressure of the fluid at its mirror image across the plane (a zero-gradient outlet), farther "
        "on it keeps them.")


class Stage(Strict):
    t: float = Field(ge=0, description="[s] Time at which the stage starts.")
    mode: Literal["open", "periodic"] = Field(
        description="open: inflow and outflow regions act; periodic: they are removed and the domain is "
        "periodic along domain.periodic (with its shift).")


class Boundaries(Strict):
    inflow: Optional[Inflow] = None
    outflow: Optional[Outflow] = None
    stages: list[Stage] = Field(default_factory=list, description="Boundary modes in time; the first starts "
                                "at t = 0. Empty: open if regions are given, else as domain.periodic says.")


# --------------------------------------------------------------------------- probes
class Probe(Strict):
    name: str = Field(description="File stem for OUT/probes/<name>*.csv and .png.")
    points: Optional[list[Vector]] = Field(None, description="[m] Explicit sampling points.")
    line: Optional[list[Vector]] = Field(None, min_length=2, max_length=2,
                                         description="[m] Segment from the first to the second point.")
    grid: Optional[list[Vector]] = Field(None, min_length=2, max_length=2,
                                         description="[m] Lower and upper corner of a box of points.")
    n: list[int] = Field([21], min_length=1, description="Points along the line (one count), or of the grid (one "
                         "for every axis or one per axis); not used beside points (a count other than the default is "
                         "warned of).")
    every: int = Field(10, ge=1, description="Sample every this many steps.")
    average: Optional[list[float]] = Field(
        None, min_length=2, max_length=2, description="[s] Time window of the running averages (null: the "
        "whole run).")


# --------------------------------------------------------------------------- fluids
class FluidBlock(Strict):
    phase: str = Field(description="Name of the phase that fills the block.")
    min: Vector = Field(description="[m] Lower corner of the block.")
    size: Vector = Field(description="[m] Edge lengths of the block. Where blocks overlap, the first listed keeps "
                         "the lattice points; points closer than dx/2 to a solid are left out (a block that places "
                         "nothing is warned of).")
    where: Optional[str] = Field(
        None, description="Keep only lattice points where this expression of x, y, z holds, e.g. "
        "'y > 1 - 0.15*sin(2*pi*x)' (numpy functions sin cos tan exp log sqrt abs, pi; "
        "comparisons, and/or/not). Null keeps the whole block.")
    velocity: Optional[Vector] = Field(None, description="[m/s] Initial velocity (null: at rest).")
    pressure: Literal["hydrostatic", "zero"] = Field(
        "hydrostatic",
        description="Initial pressure: hydrostatic, the weight of the fluid above each particle (all "
        "phases, summed along its lattice column up to the free surface; density from the inverse Tait "
        "law), or zero (rest density).")


class AirBox(Strict):
    name: Optional[str] = Field(None, description="Label used in messages.")
    min: Vector = Field(description="[m] Lower corner of a region to fill with air.")
    size: Vector = Field(description="[m] Edge lengths of the region.")


class Air(Strict):
    """Air only where it matters (paper, section 3): a band around the water and named boxes."""

    phase: str = Field(description="Name of the air phase in the phase table.")
    band_h: Optional[float] = Field(None, ge=0, description="Thickness of the air band around every "
                                    "non-air fluid block, in units of h (on a periodic axis of the first stage "
                                    "it reaches across the seam).")
    band_m: Optional[float] = Field(None, ge=0, description="[m] The same thickness in metres (give one "
                                    "of band_h, band_m).")
    boxes: list[AirBox] = Field(default_factory=list, description="Further regions seeded with air, e.g. "
                                "the tank floor.")
    refill_every: Optional[int] = Field(
        None, ge=1, description="Every N steps, put a new air particle (at rest relative to its neighbours, "
        "at their pressure) on each lattice node of the domain that has water within 2h and no particle, "
        "wall or fluid, closer than 0.9 dx: the band then follows the water surface as it moves, and voids "
        "opening in the water fill with air instead of staying empty. Adds air mass (counted as "
        "added_<air> in diagnostics.csv). Null: the air placed at the start is all there is.")
    refill_max_fill: Optional[float] = Field(
        None, gt=0, le=1.0, description="With refill_every: a node counts as free only where the particles "
        "within 2h (walls included) fill less than this share of its support, sum_b V_b W(q - x_b) < "
        "refill_max_fill (1 in a full region; at h = 1.3 dx on a lattice 0.73 at a single missing node inside, "
        "0.49 at one missing from the top row, 0.24 a spacing above the surface). Without it a node 0.9 dx from "
        "every particle is free, which in disordered water is common: air is then put into the water, where the "
        "continuity sum does not push it out. In the 8 cm stepped channel at 5 mm (with the mixing length and "
        "numerics.wall_tension) 0.5 kept the air's share of the water bulk's support at 0.12 to 0.16 against 0.38 "
        "to 0.70, and the friction factor at 0.89 to 0.90 of Ohtsu's against 0.49 to 0.65 over t = 2.5 to 10 s; "
        "0.4 gave 0.86 to 0.93, 0.6 0.78 to 0.85 (docs/validation.md, section stepped_channel_refill_fill). "
        "Null: the 0.9 dx test alone.")
    refill_open: bool = Field(
        False, description="With refill_max_fill: a free node takes air only where it connects to open space, "
        "through neighbouring nodes (the 3^d around each) whose support the other phases and the walls fill less "
        "than refill_max_fill, to a node with neither water nor wall within 2h. Air then enters at the water's "
        "surface and where voids open to it, not into a void enclosed by water and walls narrower than about 4h, "
        "which stays as it is (in disordered water such voids are common, and air put there adds to the aeration "
        "in proportion to them, more as dx falls). Open space is found locally: a wider enclosed void holds "
        "nodes with no water or wall within 2h and is refilled as open space; and across a periodic seam the "
        "connection is not followed (a void opening to the air only through the seam stays closed). In the 8 cm "
        "stepped channel without it 74 to 83 % of the cavities' air was put there by the refill, and the friction "
        "factor at t = 8.5 to 10 s was 0.92 / 0.89 / 0.71 / 0.50 of "
        "Ohtsu's at dx = 6.25 / 5 / 4.17 / 3.57 mm, the finer flows still speeding up; with it 0.78 / 0.72 / 0.89 / "
        "0.87, every flow at a terminal state, with less air (Ce 0.17 to 0.19 against Ohtsu's 0.28; docs/"
        "validation.md, section stepped_channel_refill_open). Compiled out when false.")
    prune_every: Optional[int] = Field(
        None, ge=1, description="Every N steps, delete the air particles that have drifted far from any water: "
        "those with no water in the link cells within prune_beyond_h h of their own cell (cells are about "
        "2.3 h wide, so air up to a cell width farther may stay). Counted as removed_<air> (reason far) in "
        "diagnostics.csv and summary.json; the air mass falls by what is deleted. Null: never.")
    prune_beyond_h: float = Field(
        8.0, gt=0, description="Distance from the water, in h, beyond which prune_every deletes air; "
        "keep it above the size of the air pockets that water may trap, whose inside is that far from water.")


# --------------------------------------------------------------------------- numerics
class Sgs(Strict):
    enabled: bool = Field(False, description="Smagorinsky sub-grid viscosity mu_t = rho (Cs dx)^2 |S| "
                          "(compiled out when false).")
    cs: float = Field(0.12, gt=0, le=0.5, description="Smagorinsky constant Cs.")
    mixing_length: float | None = Field(
        None, gt=0, description="Prandtl's mixing length near the solids, in m: the length in mu_t becomes "
        "l = max(Cs dx, min(kappa d, mixing_length)), d the distance to the nearest solid surface, so that "
        "the unresolved near-wall turbulence of a coarse run is modelled (the paper's sub-grid model of the "
        "flow near solid boundaries, its ref. 14, is not given). This value is the cap of l away from the "
        "walls; Escudier's 0.09 delta for a turbulent boundary layer of thickness delta is the usual choice. "
        "Needs enabled: true and at least one solid. Null: l = Cs dx everywhere. In the 8 cm stepped channel, "
        "4.5 mm (0.09 of Ohtsu's Y90) with air.refill_every null raised the terminal friction factor from 0.013 "
        "to 0.097 (Ohtsu 0.17) by t = 10 s. Run to t = 16 s, f was 0.121 / 0.101 / 0.066 / 0.075 at dx = 6.25 / "
        "5 / 4.17 / 3.57 mm, the finer two after their step cavities emptied; with numerics.wall_tension as well "
        "the cavities stayed full and f was 0.82 to 0.92 of Ohtsu's at each spacing. configs/stepped_channel_d080.yaml "
        "and _d180.yaml set it (4.5 and 8.8 mm, 0.09 of Ohtsu's Y90 at each depth), with wall_tension and no air "
        "refill: f is 0.83 to 0.93 of Ohtsu's at 8 cm (dx 6.25 to 3.57 mm) and 0.90 to 1.00 at 18 cm (6.25 to "
        "4.17 mm), where 4.5 mm gave half of it (docs/validation.md, sections stepped_channel_mixing, "
        "stepped_channel_mixing_dx, stepped_channel_wall_tension_dx, stepped_channel_refill_fill_d180_ml, "
        "stepped_channel_norefill and stepped_channel_norefill_d180).")
    kappa: float = Field(0.41, gt=0, le=1.0, description="von Karman constant in the mixing length kappa d "
                         "(used only with mixing_length).")


class Guard(Strict):
    density_band: list[float] = Field(
        [0.5, 2.0], min_length=2, max_length=2,
        description="Allowed range of rho/rho0 for fluid particles; outside it the run stops (exit 3).")
    domain_margin_h: float = Field(1.0, ge=0, description="How far (in h) a fluid particle may be outside "
                                   "the domain box before the run stops.")
    remove_escaped: list[str] = Field(
        default_factory=list, description="Phases whose particles are deleted, and counted in diagnostics "
        "(removed_<phase>), instead of stopping the run when they leave the domain, are driven into a wall "
        "layer (three quarters of the kernel support in walls), leave their density band or move faster "
        "than c0; e.g. [air].")


class Numerics(Strict):
    dx: float = Field(gt=0, description="[m] Initial particle spacing.")
    h_over_dx: float = Field(
        1.3, ge=1.0, le=3.0,
        description="Smoothing length over spacing; support is 2h. With the cubic spline, particles pair from "
                    "about 1.3 up where the flow squeezes them: in the dam break's collapse 17 to 27 % of the water "
                    "had another particle within 0.5 dx at 1.3, 0.2 to 2.3 % at 1.2 (docs/benchmarks.md, section "
                    "h_over_dx). configs/dam_break.yaml and both obstacle scenes set 1.2 (the single-phase one with "
                    "numerics.wall_separation isolated). Below 1.5 the "
                    "lattice sum of the viscous term (Eq. 9) falls short of its continuum value (3.3 % at 1.3, "
                    "9.7 % at 1.2), so viscous flows want 1.5 (configs/poiseuille.yaml).")
    kernel: Literal["cubic_spline", "wendland_c2"] = Field(
        "cubic_spline", description="Smoothing kernel: the paper's cubic spline (Eq. 12) or Wendland C2.")
    continuity: Literal["eq6", "eq5", "volume"] = Field(
        "eq6", description="Continuity form: Eq. 6 (paper), Eq. 5 as printed, or the Colagrossi-Landrini "
        "volume form rho_a sum V_b v_ab.gradW.")
    momentum: Literal["paper", "textbook", "volume", "hu_adams"] = Field(
        "paper", description="Pressure term: Eq. 8 (m_b/rho_a)(p_a/rho_a + p_b/rho_b), textbook "
        "m_b(p_a/rho_a^2 + p_b/rho_b^2), volume form (1/rho_a) V_b (p_a + p_b), or Hu and Adams (2006) "
        "(V_a^2 + V_b^2)/m_a with the density-weighted pair pressure.")
    sgs: Sgs = Field(default_factory=Sgs, description="Sub-grid turbulence model.")
    artificial_viscosity: float = Field(
        0.02, ge=0, le=1.0,
        description="Monaghan's alpha: Pi_ab = -alpha c0 h (v_ab.r_ab)/(rho_ab (r^2 + 0.01 h^2)) for approaching "
        "pairs, added to Eq. 9 (compiled out at 0). At water's viscosity the physical and sub-grid terms alone "
        "do not damp the noise of a collapsing column; 0.02 keeps the dam break stable (docs/validation.md). "
        "Set 0 for laminar viscous flows such as Poiseuille.")
    artificial_viscosity_walls: bool = Field(
        True, description="Whether fluid particles and the particles of no-slip walls form artificial viscosity "
        "pairs (a wall at rest, v_b = 0). The term is first order in h, and next to a wall it acts as a friction "
        "far above water's: in the dam break at a/dx = 40 and 73 it holds the surge front back by 1.1 to 1.6 "
        "particle spacings (docs/benchmarks.md, section wall_av). false keeps it to pairs of fluid particles; the "
        "physical no-slip viscosity (Eq. 9 with the mirrored velocity) stays. Compiled out when false. "
        "configs/dam_break.yaml sets false; the other shipped configs keep the default (the obstacle scenes "
        "and the 8 cm stepped channel, run both ways, gained nothing against their data: docs/validation.md).")
    wall_separation: Literal["stretch", "free", "isolated"] = Field(
        "stretch", description="How a fluid particle that moves away from a wall changes its density in the "
        "continuity sum. stretch: Eq. 6 as for any pair, so a particle leaving a wall loses the wall's share of its "
        "support (0.21 rho0 for a lone particle half a spacing above a plane floor at h/dx 1.3, tests/test_walls.py; "
        "more where fluid also leaves it), and since the wall pairs of the momentum sum never pull (pressures "
        "floored at the background pressure, unless numerics.wall_tension) only its fluid neighbours can hold it "
        "back. free: a wall pair whose "
        "ends move apart while the fluid end is in tension (p below the background pressure) is left out of the "
        "continuity sum, so a detaching particle keeps the density of zero pressure. It is not consistent: near a "
        "wall the pairs that approach still count and those that part do not, and in the dam break (h/dx 1.2) the "
        "front ran 1.9 and 3.9 dx ahead of the converged front at a/dx = 40 and 73 (error_ref 2.1 and 2.3 % "
        "against 0.73 and 0.53 %). No shipped config uses it (docs/validation.md, section two_phase). isolated: "
        "free only for a particle whose fluid share of the support (sum of V_b W_ab over its fluid neighbours and "
        "itself, from the step before) is below numerics.isolated_share: drops and films with few neighbours, "
        "not the bulk along a wall. In the dam break it gives the front of stretch (error_ref 0.731 and 0.526 % "
        "against 0.730 and 0.526 % at a/dx = 40 and 73), and it lets configs/dam_break_obstacle.yaml run at h/dx "
        "1.2, which sets it. Compiled out with stretch; with isolated the momentum walk also sums the fluid "
        "share (one more kernel value per pair, 4 bytes per particle).")
    wall_tension: bool = Field(
        False, description="Whether a wall pair of the momentum sum takes the fluid's tension. false: both "
        "pressures of a fluid-wall pair are floored at the background pressure, so a wall pushes and never pulls, "
        "and fluid below the background pressure next to a wall is pulled off it by its fluid neighbours alone "
        "(in a uniform tension of -100 Pa the row on a floor is pulled off at 9 m/s^2, tests/test_walls.py). true: "
        "the pair uses the pressures as they are (the wall's extrapolated from the fluid), so a wall holds fluid in "
        "tension as fluid does. Needs numerics.wall_clearance above 0: without it particles were drawn through the "
        "wall layers in the dam break and the stepped channel; not with numerics.integrator verlet. In the 8 cm "
        "stepped channel at 5 mm without the air refill it kept the step cavities full of water (0.7 against 44 % "
        "of their area empty over t = 8.5 to 10 s) and raised the friction factor 1.2 to 1.4 times, still a third "
        "of Ohtsu's; with the plain refill the cavities filled with air either way and f stayed "
        "the same (0.0116 against 0.0112 over t = 5.5 to 7 s). With the mixing length of numerics.sgs as well (no "
        "refill, t = 16 s) f was 0.82 to 0.92 of Ohtsu's at dx = 6.25 to 3.57 mm, where without it f fell to "
        "0.41 to 0.45 of Ohtsu's as the cavities emptied; with the mixing length and the refill, 0.49 against 0.19 "
        "of Ohtsu's at 5 mm over t = 8.5 to 10 s, falling as air gathers in the cavities, and 0.89 with "
        "air.refill_max_fill 0.5 as well, 0.72 with air.refill_open too; configs/stepped_channel_d080.yaml ships "
        "it without the refill (0.83 to 0.93 of Ohtsu's at dx 6.25 to 3.57 mm). In the 18 cm channel, "
        "whose cavities did not empty either way, it added 11 % to f (0.50 of Ohtsu's). In the dam break (a/dx "
        "40) the tension and the clearance together moved the front by 0.02 dx (error_ref 0.86 against 0.73 %). "
        "numerics.wall_separation free and isolated still leave a parting wall pair in tension out of Eq. 6; the "
        "two were not run together. false compiles the kernel as without the key; "
        "true compiles the floor out (docs/validation.md, sections stepped_channel_wall_tension, _dx, _refill "
        "and _d180; stepped_channel_refill_fill).")
    isolated_share: float = Field(
        0.5, gt=0.0, lt=1.0, description="With numerics.wall_separation isolated: the fluid share of the kernel "
        "support below which a particle counts as isolated (1 in the bulk; at h/dx 1.2 with the cubic spline "
        "0.32 for a lone particle, 0.44 for a pair and about 0.57 in a film one particle thick). Not used "
        "otherwise.")
    mass_modification: Literal["none", "cross", "light"] = Field(
        "none", description="Mass in cross-phase pairs of the continuity sum: none (m_b), cross (rho_a V_b "
        "for every cross-phase pair, physics.md's minimal reading of the paper), or light (min(m_b, "
        "rho_a V_b): the light particle sees the heavy one's volume, the heavy particle keeps m_b).")
    background_pressure: float = Field(
        0.0, ge=0, description="[Pa] Constant added to every phase's Tait pressure (a cure for tensile "
        "instability in closed domains; at a free surface it pushes particles out).")
    density_diffusion: float = Field(
        0.0, ge=0, le=1.0,
        description="delta-SPH coefficient delta (Molteni and Colagrossi 2009, hydrostatic part removed as in "
        "Fourtakas et al. 2019), between fluid particles of the same phase (compiled out at 0).")
    shifting: float = Field(
        0.0, ge=0, le=10.0,
        description="Coefficient A of particle shifting (0: off, compiled out). After each step a fluid particle "
        "moves by -A h U dt sum_b V_b (1 + 0.2 (W_ab / W(dx))^4) grad_a W_ab, over its own phase and the walls: "
        "Fickian shifting toward where particles are sparse (Lind et al. 2012) with the anti-clustering term and "
        "the global speed scale U of the delta+-SPH of Sun et al. (2017), U the largest speed of the step before "
        "(A = 4 is their shift of CFL Ma (2h)^2 when dt = CFL h / c0). Density and velocity are not corrected. "
        "Near a free surface or another phase the support is incomplete and the shift fades out: it is scaled by "
        "2 (div r - d + 1/2), clipped to [0, 1], with div r = -sum_b V_b r_ab . grad_a W_ab (d in the interior, "
        "about d/2 at a free surface). In the Taylor-Green vortex (docs/benchmarks.md) A = 6 keeps the decay "
        "within a few per cent where the unshifted lattice clusters along the strain and decays 2-6x too fast.")
    wall_repulsion: float = Field(
        0.0, ge=0, le=1.0,
        description="Reach r0 of a short-range wall force, in units of dx (0: off, compiled out). A fluid "
        "particle closer than r0 to a wall particle is pushed away with the Lennard-Jones-type force of "
        "Monaghan (1994), a = D ((r0/r)^4 - (r0/r)^2) r/r^2 with D = (0.1 c0)^2. A particle on the lattice is "
        "dx from the nearest wall particle, so a reach of 0.5 acts only on a particle that has gone halfway "
        "into the wall layer (a thin film pressed into a convex corner, which the wall pressure alone does "
        "not stop).")
    wall_clearance: float = Field(
        0.0, ge=0, le=0.5,
        description="Least distance d_min, in units of dx, that a fluid particle keeps from a solid surface (0: off, "
        "compiled out). The solid is taken as the union of its wall particles' lattice cells; a fluid particle "
        "closer than d_min to the nearest cell after a step (or inside one, where the wall particle's depth and "
        "surface normal place the surface) is moved back to d_min along the normal and loses its velocity "
        "component into the wall (an inelastic contact). Particles on the lattice sit 0.5 dx from the surface. "
        "Contacts are counted (wall_contacts in summary.json, contacts_<phase> in diagnostics.csv). Mass is "
        "untouched: this keeps a light phase, which the wall pressure cannot hold against the heavy one, out of "
        "the wall layers without deleting it.")
    wall_repulsion_scaling: Literal["acceleration", "pressure"] = Field(
        "acceleration", description="How D of the wall force depends on the phase: acceleration (the same D "
        "for every phase), or pressure (D_k = (0.1 c0)^2 rho0_max / rho0_k: the same force per unit volume, "
        "so a light phase pushed by the heavy one's pressure is held off the wall as firmly as the heavy "
        "phase; the same as acceleration in a single-phase scene).")
    link_cell_reach: Literal[1, 2] = Field(
        1, description="Link cells per kernel support along each axis (compile-time): 1 for cells at least "
        "2h + skin wide and a walk over the 3^d cells around a particle, 2 for cells half that width and a walk "
        "over 5^d cells, which visits fewer candidates (in 2D an area of 25 (h + skin/2)^2 instead of "
        "9 (2h + skin)^2) in more, shorter rows (docs/benchmarks.md compares the two in the 2D dam "
        "break). The pairs found are the same; only the order of the sums differs.")
    link_cell_skin: float = Field(
        0.3, gt=0, le=1.0,
        description="Extra link cell width, in h, beyond the support 2h. The continuity walk evaluates pairs at "
        "the midpoint of the step in the cells of its end, so the step keeps dt |v|max below half the skin "
        "(the 'skin' limit in summary.json); a wider skin allows longer steps for more candidates. A periodic "
        "axis too short for 3 cells of that width (5 with reach 2) gets narrower cells, down to a skin of 0.05 h.")
    integrator: Literal["midpoint", "verlet"] = Field(
        "midpoint", description="Time integration (compile-time). midpoint: kick, drift, the continuity sum at the "
        "step's midpoint positions, the wall condition, the momentum sum at the end positions, kick: two neighbour "
        "walks per step, and a sound wave is kept exactly up to omega dt = 2. verlet: the two-step leapfrog of "
        "DualSPHysics (v and rho at n+1 from those at n-1 and the rates at n, x by a Taylor step): both rates from "
        "one walk, each pair once, with no skin limit on the step (so numerics.link_cell_skin can be 0.05), but a "
        "sound wave is kept only up to omega dt = 1 and a damping term makes its odd-even mode grow, which "
        "numerics.verlet_filter holds. In the dam break at CFL 0.6 it took 1.23 to 1.44 times less wall time to "
        "t = 0.4 s at the same front error and ran to 1 s, but at CFL 0.7 (where midpoint runs to 1 s) the run "
        "stopped: the tip of a thin sheet of the jet, 7 neighbours within 2h, oscillated at omega dt = 0.97, past "
        "the filtered leapfrog's limit of 0.935 (scripts/trace_particle.py), and the filter at 0.1 stopped one of "
        "two runs at 0.6 "
        "(docs/benchmarks.md, sections integrator_stability and verlet); no shipped config uses it. Only for 2D "
        "scenes with the pair-once walk (runtime.pair_walk auto on the CPU, or once) and without the sub-grid "
        "viscosity, density diffusion (unless numerics.verlet_damping is lagged), wall separation rules other "
        "than stretch, inflow and outflow, particle shifting or the wall clearance. Sliding walls (solids[].velocity) "
        "run with it: the start-up Couette flow at 40 across is within 0.12 % of V0 of the series with the lagged "
        "damping (tests/test_validation.py) and 0.10 % with the centred one (by hand, 119,600 steps against "
        "12,000), as with midpoint.")
    verlet_filter: float = Field(
        0.05, ge=0.0, le=0.5, description="With numerics.integrator verlet: nu of the Robert-Asselin filter, "
        "y^n + nu (y^{n+1} - 2 y^n + y^{n-1}) kept as the velocity and density of the step before, which damps "
        "the leapfrog's odd-even mode (a sound wave at omega dt = 0.6 by 1.1 % per step, slow motion hardly at "
        "all); 0 turns it off, which numerics.verlet_damping centred refuses in a viscous fluid: the viscous "
        "terms' odd-even mode would grow at any step, and Euler steps (numerics.verlet_steps) only reset it. Not "
        "used otherwise.")
    verlet_damping: Literal["centred", "lagged"] = Field(
        "centred", description="With numerics.integrator verlet: where the leapfrog takes its damping terms "
        "(the viscosity, the artificial viscosity and the density diffusion). centred: from the walk at n, "
        "with the pressure and continuity rates, which lets the odd-even mode grow under any damping (what "
        "numerics.verlet_filter holds). lagged: from the walk of the step before (n-1), kept one step, a "
        "forward step over 2 dt for the damping alone, which damps the odd-even mode too: in the linear analysis "
        "a sound wave is kept up to omega dt = 0.99 at the artificial viscosity's damping without a filter, "
        "against 0.935 with the filter of 0.05 (docs/benchmarks.md, section integrator_stability), but the "
        "dam break without the filter stopped at t = 0.43 s, so keep numerics.verlet_filter; the density "
        "diffusion can run. Costs 16 B per particle more in 2D f32 (24 with the density diffusion) and 3 to 8 % "
        "a step. In the dam break it "
        "ran with the density diffusion at CFL 0.6 and stopped later than centred at CFL 0.65 and 0.7, but it "
        "stopped there too (docs/benchmarks.md, section verlet). Not used otherwise.")
    verlet_steps: Optional[int] = Field(
        None, ge=1, le=1000, description="With numerics.integrator verlet: an Euler step every this many steps, "
        "the way DualSPHysics ties the odd and even steps (its VerletSteps, 40 there); null: only the first step. An "
        "Euler step lets a sound wave grow: at CFL 0.6 with the filter off, an Euler step every 40 steps stopped the "
        "dam break at t = 0.43 s and every 10 at t = 0.098 s, where the filter alone ran to 1 s. Not used otherwise.")
    c0: Optional[float] = Field(None, gt=0, description="[m/s] Sound speed; null derives c0_factor * u_ref.")
    c0_factor: float = Field(10.0, gt=0, description="c0 = c0_factor * u_ref when c0 is null.")
    u_ref: Optional[float] = Field(
        None, gt=0, description="[m/s] Expected maximum flow speed; null: sqrt(2 |g| H) with H the height "
        "along gravity of the liquids' fluid blocks (the water column, not the air above it: a phase below a tenth "
        "of the densest's rho0 is left out; an error when gravity is zero).")
    cfl: float = Field(0.2, gt=0, le=1.0, description="Acoustic limit dt <= cfl h/(c0 + |v|max).")
    cfl_force: float = Field(0.25, gt=0, le=1.0, description="Force limit dt <= cfl_force sqrt(h/|a|max).")
    cfl_viscous: float = Field(0.125, gt=0, le=1.0, description="Viscous limit dt <= cfl_viscous h^2/nu_max, for "
        "numerics.integrator midpoint, which keeps a decaying viscous mode up to sigma dt = 2. verlet steps at "
        "cfl_viscous s* / 2, s* its own limit (sph_taichi/physics/integrators.py): 0.048 of it with the centred "
        "leapfrog and the filter 0.05 (s* = 2 nu / (1 + nu)), 0.475 with the lagged damping (s* = 0.95). Without "
        "that factor configs/poiseuille.yaml failed within 0.05 s with either damping (docs/benchmarks.md, "
        "section viscous_step).")
    t_end: float = Field(gt=0, description="[s] Simulated end time.")
    max_steps: Optional[int] = Field(None, ge=1, description="Stop after this many steps (null: no limit).")
    precision: Literal["f32", "f64"] = Field("f32", description="Floating-point precision of the fields.")
    wall_layers: Optional[int] = Field(None, ge=1, le=10, description="Wall layer count; null: ceil(2h/dx).")
    capacity: Optional[int] = Field(
        None, ge=1, description="Particle capacity of the fields; null: the initial count, or with an inflow "
        "enough to fill the domain and the regions. A run that needs more stops with a message.")
    guard: Guard = Field(default_factory=Guard, description="Instability guard.")


# --------------------------------------------------------------------------- output / runtime
OUTPUT_FIELDS = ("velocity", "pressure", "density", "mass", "phase", "kind", "id")
OutputField = Literal["velocity", "pressure", "density", "mass", "phase", "kind", "id"]


class Output(Strict):
    interval: Optional[float] = Field(None, gt=0, description="[s] Time between frames; null: t_end/50.")
    frames: bool = Field(True, description="Write frames/*.vtp and series.pvd.")
    fields: list[OutputField] = Field(list(OUTPUT_FIELDS), min_length=1, description="Point arrays in frames.")
    compress: bool = Field(True, description="zlib-compress the VTP arrays.")
    checkpoint: bool = Field(True, description="Write checkpoint.npz (the full solver state, replaced each time) at "
                             "every output time and at the end, from which `python -m sph_taichi resume OUT` goes "
                             "on: after a crash, a Ctrl-C (which stops after the current step and writes one), an "
                             "unstable end (from the last output before it, e.g. with a smaller numerics.cfl) or to "
                             "run a finished run further (a larger numerics.t_end); SIGTERM stops a run as a Ctrl-C "
                             "does. It holds every solver field at the capacity: 85 to 90 bytes per particle in the "
                             "dam break; the probes' samples are appended to checkpoint_probes/. The first of a "
                             "process compiles Taichi's copies out of the fields, one kernel per group of fields of "
                             "one shape and type (0.2 s with the kernel cache filled, 0.8 s without); later ones copy "
                             "in 2 to 4 ms at 4k to 80k particles and are written behind the frames "
                             "(docs/benchmarks.md, section checkpoint).")


class Runtime(Strict):
    arch: Literal["cpu", "gpu", "cuda", "vulkan", "metal"] = Field(
        "cpu", description="Taichi backend; gpu = best available, falls back to cpu with a warning.")
    threads: Optional[int] = Field(None, ge=1, description="CPU threads (null: all cores).")
    offline_cache: bool = Field(True, description="Keep compiled kernels on disk between runs.")
    fast_math: bool = Field(True, description="Let the compiler reorder floating-point operations (faster); "
                            "false keeps the IEEE order, so builds that differ only in compiled-out code "
                            "(e.g. an unused second phase) give bit-identical results.")
    advanced_optimization: Optional[bool] = Field(
        None, description="Taichi's advanced IR optimisation passes (ti.init's advanced_optimization). null: "
        "Taichi's default (on), unless the environment variable TI_ADVANCED_OPTIMIZATION says otherwise (the test "
        "suite sets it to 0). Off, the kernels of a new structure compile in about half the time, and the step "
        "takes 10 to 12 % longer (docs/benchmarks.md, section compile): for short runs that compile more than they "
        "step.")
    light_passes: Literal["auto", "serial", "parallel"] = Field(
        "auto", description="How the light per-particle passes of a step run (binning, reorder, equation of "
        "state, kicks): serial on the calling thread, or as parallel tasks, each of which costs a thread-pool "
        "dispatch of about 0.05-0.1 ms on the CPU (measured on a 2-core virtual machine). auto: serial on the "
        "CPU with one thread, or while the capacity x (1 - 1/threads) is at most 55,000 (a capacity of 110,000 "
        "on two threads; a cost model fitted to that machine's profile), parallel otherwise and always on a "
        "GPU; serial on a GPU runs each pass on one GPU thread (a warning says so). The results are the same "
        "bit for bit either way; the neighbour walks are always parallel.")
    pair_walk: Literal["auto", "gather", "once"] = Field(
        "auto", description="How the momentum walk visits the neighbours. gather: every particle sums over "
        "the link cells around its own (3 x 3, or 5 x 5 with link_cell_reach 2), so each pair is evaluated "
        "from both ends. once: each pair is found once (half the stencil) and both particles get their "
        "part; the cells are taken in strips of alternating colours, so no atomics are needed. once needs "
        "2D and an axis that is not periodic. The sums (the acceleration, and those of particle shifting, "
        "the wall clearance and remove_escaped) are the same up to round-off (another order of addition). "
        "auto: once on "
        "the CPU where the scene allows it, gather otherwise and always on a GPU (a strip is one GPU "
        "thread's work). With once, the continuity walk also finds each pair once, with the continuity "
        "form eq6 (with the mass modification, the density diffusion and the sub-grid viscosity's "
        "velocity gradient; summary.json's continuity_walk says which walk ran); it gathers otherwise.")


# --------------------------------------------------------------------------- render
RENDER_FIELDS = ("phase", "speed", "pressure", "density", "vorticity")
RenderField = Literal["phase", "speed", "pressure", "density", "vorticity"]


class Render(Strict):
    enabled: bool = Field(
        True, description="Render when the run ends (also after an unstable run, from the frames it kept); "
        "false keeps these settings for `python -m sph_taichi render OUT` only.")
    output: Optional[str] = Field(
        "animation.mp4", description="Movie file, relative to the run folder: a name ending in .mp4 (H.264) or "
        ".gif. Null: no movie, stills only.")
    stills: list[float] = Field(
        default_factory=list, description="[s] Times of still images, each written as still_t<time>.png "
        "(e.g. still_t0.400.png) from the frame nearest that time.")
    field: RenderField = Field(
        "phase", description="Colour by phase (water blue, air light and drawn smaller, walls grey), speed "
        "|v| [m/s], pressure [Pa], density [kg/m^3] or vorticity [1/s] (z component in 2D, magnitude in 3D; "
        "computed from the frame's velocities).")
    cmap: Optional[str] = Field(
        None, description="Matplotlib colour map of a scalar field; null: viridis, or coolwarm for vorticity in 2D.")
    range: Optional[list[float]] = Field(
        None, min_length=2, max_length=2,
        description="[unit of the field] Colour range [low, high], the same in every frame; null: the 0.5th to "
        "99.5th percentile of the fluid over all frames (symmetric about zero for vorticity in 2D).")
    size: list[int] = Field([1280, 720], min_length=2, max_length=2,
                            description="[px] Image width and height (even numbers for .mp4).")
    fps: int = Field(25, ge=1, le=120, description="[1/s] Movie frames per second; one movie frame per saved "
                     "frame.")
    point_size: Optional[float] = Field(
        None, gt=0, description="[m] Diameter of a drawn particle in world units; null: numerics.dx. Light "
        "phases (rest density below a tenth of the heaviest, e.g. air) are drawn at half this size.")
    walls: bool = Field(True, description="Draw the wall particles (grey).")
    time_stamp: bool = Field(True, description="Write the simulated time in the top left corner.")
    colorbar: bool = Field(True, description="Show the colour bar of a scalar field, or the legend of the "
                           "phases when colouring by phase.")
    view: Optional[list[Vector]] = Field(
        None, min_length=2, max_length=2,
        description="[m] Region to frame, [lower corner, upper corner] with dim entries each, e.g. "
        "[[0, 0], [0.3, 0.2]], of which only the particles inside are drawn; null: the domain and the walls "
        "around it, with a small margin.")


# --------------------------------------------------------------------------- scene
class Scene(Strict):
    name: Optional[str] = Field(None, description="Scene name (default: the file name).")
    description: Optional[str] = Field(None, description="Free text.")
    dim: Literal[2, 3] = Field(2, description="Number of space dimensions (compile-time).")
    domain: Domain
    gravity: Vector = Field(description="[m/s^2] Body acceleration, one entry per axis.")
    phases: list[Phase] = Field(min_length=1, max_length=4, description="Phase table.")
    solids: list[Solid] = Field(default_factory=list, description="Solid bodies; wall layers are generated "
                                "behind their surfaces.")
    fluids: list[FluidBlock] = Field(min_length=1, description="Fluid blocks.")
    air: Optional[Air] = Field(None, description="Air seeded around the water and in boxes, on the water's "
                               "lattice, never inside solids or other fluid.")
    boundaries: Boundaries = Field(default_factory=Boundaries, description="Inflow and outflow regions, and "
                                   "the boundary mode in time.")
    probes: list[Probe] = Field(default_factory=list, description="Fixed sampling points with SPH "
                                "interpolation (Eq. 14) and running time averages.")
    numerics: Numerics
    output: Output = Field(default_factory=Output)
    runtime: Runtime = Field(default_factory=Runtime)
    render: Optional[Render] = Field(
        None, description="Movie and stills rendered offscreen from the frames when the run ends; null: none "
        "(render later with `python -m sph_taichi render OUT`).")
