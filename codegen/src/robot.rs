//! The `[robot]` table: which phases and events make one running step, and the roles the
//! runtime needs to simulate, search gaits for and control the robot; lowered with located
//! errors, then emitted as the model's `Robot` type (an impl of the runtime's robot trait).
//!
//! Roles: the point whose reaching the ground means a fall, the stance coordinate that must
//! stay positive (a spring's length), the stance input that the flat foot carries (its ZMP),
//! the parameters a "model error" scales, the default gait speed and the family of touchdown
//! poses (in the stance leg's lean `alpha`) that seeds the passive gait search.

use crate::diagnostic::{Diagnostic, Source};
use crate::emit::{ident, Emitter, Hoist};
use crate::expr::{Arena, ExprId, SymbolKind};
use crate::lower::{Anchor, Event, MapScope, Model, Param, Phase, PointDef};
use crate::parse_expr::parse_expression;
use crate::schema::{RobotSection, SStr};
use proc_macro2::TokenStream;
use quote::quote;
use toml::Spanned;

/// The validated `[robot]` table.
#[derive(Clone, Debug)]
pub struct RobotRoles {
    /// Index of the stance phase.
    pub stance: usize,
    /// Index of the flight phase.
    pub flight: usize,
    /// Index of the takeoff event (stance to flight).
    pub takeoff: usize,
    /// Index of the touchdown event (flight to stance).
    pub touchdown: usize,
    /// The point (index in the phases' points) whose height reaching zero means a fall.
    pub fall_point: usize,
    /// The pinned stance point (the stance foot).
    pub stance_foot: usize,
    /// The stance coordinate that must stay positive.
    pub spring: Option<usize>,
    /// The stance input (index among the stance inputs) that the flat foot carries.
    pub ankle_torque: Option<usize>,
    /// The flat foot's length, an expression of the parameters.
    pub foot_length: Option<ExprId>,
    /// Parameter index and factor of a model error.
    pub model_error: Vec<(usize, f64)>,
    /// The `[robot.limits]` table with its defaults.
    pub limits: ContactLimits,
    /// The default gait speed, m/s.
    pub default_speed: Option<f64>,
    /// False if the model declares that it has no passive gait to search for.
    pub passive_gait: bool,
    /// Touchdown pose: an expression in the parameters and `alpha` per stance coordinate.
    pub pose: Vec<Option<ExprId>>,
    /// The symbols `alpha` and `pi` of the pose expressions.
    pub pose_symbols: [ExprId; 2],
}

fn find_index(
    source: &Source,
    names: &[&str],
    name: &SStr,
    what: &str,
) -> Result<usize, Diagnostic> {
    names
        .iter()
        .position(|n| *n == name.get_ref())
        .ok_or_else(|| {
            source
                .error(name.span(), format!("unknown {what} `{}`", name.get_ref()))
                .help(format!("known {what}s: {}", names.join(", ")))
        })
}

/// `[robot.limits]`, with its defaults ([`ContactLimits::DEFAULT`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLimits {
    /// Friction coefficient μ: |F_t| ≤ μ N.
    pub friction: f64,
    /// Smallest normal force in stance, as a fraction of the weight.
    pub min_normal_fraction: f64,
    /// Smallest value of the spring coordinate in stance.
    pub min_spring: f64,
}

impl ContactLimits {
    /// μ = 1, N ≥ 5 % of the weight, the spring coordinate above 0.
    pub const DEFAULT: ContactLimits = ContactLimits {
        friction: 1.0,
        min_normal_fraction: 0.05,
        min_spring: 0.0,
    };
}

/// What the `[robot]` table is checked against: the model lowered so far.
pub struct RobotScope<'a> {
    /// The model file.
    pub source: &'a Source,
    /// The parameters.
    pub params: &'a [Param],
    /// The parameters' names, for the expressions of the table.
    pub param_scope: &'a MapScope,
    /// The phases.
    pub phases: &'a [Phase],
    /// The events.
    pub events: &'a [Event],
    /// The points.
    pub points: &'a [PointDef],
    /// The actuators' names, by actuator index.
    pub actuator_names: &'a [&'a str],
}

/// The stance and flight phases and the takeoff and touchdown events of a robot.
struct Step {
    stance: usize,
    flight: usize,
    takeoff: usize,
    touchdown: usize,
}

/// Checks the `[robot]` table against the model's phases, events, points, inputs and
/// parameters, and parses the pose expressions.
pub fn lower_robot(
    scope: &RobotScope<'_>,
    section: &Spanned<RobotSection>,
    arena: &mut Arena,
) -> Result<RobotRoles, Diagnostic> {
    let r = section.get_ref();
    let source = scope.source;
    let step = lower_step(scope, r)?;
    let stance_foot = lower_anchors(scope, r, &step)?;
    let stance = &scope.phases[step.stance];
    let point_names: Vec<&str> = scope.points.iter().map(|p| p.name.as_str()).collect();
    let fall_point = find_index(source, &point_names, &r.fall_point, "point")?;
    if fall_point == stance_foot {
        return Err(source.error(
            r.fall_point.span(),
            "the fall point cannot be the stance foot (it is always on the ground)",
        ));
    }
    let stance_coords: Vec<&str> = stance.coords.iter().map(|s| s.as_str()).collect();
    let spring = r
        .spring
        .as_ref()
        .map(|s| find_index(source, &stance_coords, s, "stance coordinate"))
        .transpose()?;
    let stance_inputs: Vec<&str> = stance
        .inputs
        .iter()
        .map(|&i| scope.actuator_names[i])
        .collect();
    let ankle_torque = r
        .ankle_torque
        .as_ref()
        .map(|s| find_index(source, &stance_inputs, s, "stance input"))
        .transpose()?;
    let foot_length = match &r.foot_length {
        Some(e) => {
            let text = crate::lower::expr_text(source, e)?;
            let mut names = MapScope {
                names: scope.param_scope.names.clone(),
            };
            Some(parse_expression(source, &text, arena, &mut names)?)
        }
        None => None,
    };
    let model_error = lower_model_error(scope, r)?;
    let limits = lower_limits(scope.source, r)?;
    let gait = lower_gait(scope, r, &stance_coords, arena)?;
    Ok(RobotRoles {
        stance: step.stance,
        flight: step.flight,
        takeoff: step.takeoff,
        touchdown: step.touchdown,
        fall_point,
        stance_foot,
        spring,
        ankle_torque,
        foot_length,
        model_error,
        limits,
        default_speed: gait.default_speed,
        passive_gait: gait.passive,
        pose: gait.pose,
        pose_symbols: gait.symbols,
    })
}

/// The table's phases and events: two different phases, a takeoff from stance to flight and
/// a touchdown back that conserves something (it is an impact).
fn lower_step(scope: &RobotScope<'_>, r: &RobotSection) -> Result<Step, Diagnostic> {
    let (source, phases, events) = (scope.source, scope.phases, scope.events);
    let phase_names: Vec<&str> = phases.iter().map(|p| p.name.as_str()).collect();
    let event_names: Vec<&str> = events.iter().map(|e| e.name.as_str()).collect();
    let stance = find_index(source, &phase_names, &r.stance, "phase")?;
    let flight = find_index(source, &phase_names, &r.flight, "phase")?;
    if stance == flight {
        return Err(source.error(
            r.flight.span(),
            "the flight phase must differ from the stance phase",
        ));
    }
    let takeoff = find_index(source, &event_names, &r.takeoff, "event")?;
    let touchdown = find_index(source, &event_names, &r.touchdown, "event")?;
    for (ev, name, from, to, what) in [
        (takeoff, &r.takeoff, stance, flight, "takeoff"),
        (touchdown, &r.touchdown, flight, stance, "touchdown"),
    ] {
        let e = &events[ev];
        if e.from != from || e.to != to {
            return Err(source
                .error(
                    name.span(),
                    format!(
                        "the {what} event `{}` goes from `{}` to `{}`, not from `{}` to `{}`",
                        e.name,
                        phases[e.from].name,
                        phases[e.to].name,
                        phases[from].name,
                        phases[to].name
                    ),
                )
                .help("takeoff goes from the stance phase to the flight phase, touchdown back"));
        }
    }
    if events[touchdown].laws.is_empty() {
        return Err(source
            .error(r.touchdown.span(), format!("the touchdown event `{}` conserves nothing", r.touchdown.get_ref()))
            .help("a touchdown is an impact: list one conservation law per stance coordinate in its `conserve`"));
    }
    Ok(Step {
        stance,
        flight,
        takeoff,
        touchdown,
    })
}

/// The stance foot: the point the stance phase pins (the flight phase pins none).
fn lower_anchors(
    scope: &RobotScope<'_>,
    r: &RobotSection,
    step: &Step,
) -> Result<usize, Diagnostic> {
    let source = scope.source;
    let Anchor::Pin(stance_foot) = scope.phases[step.stance].anchor else {
        return Err(source
            .error(
                r.stance.span(),
                format!("the stance phase `{}` pins no point", r.stance.get_ref()),
            )
            .help("a stance phase stands on its foot: give it `pin = \"<foot point>\"`"));
    };
    if matches!(scope.phases[step.flight].anchor, Anchor::Pin(_)) {
        return Err(source
            .error(r.flight.span(), format!("the flight phase `{}` pins a point", r.flight.get_ref()))
            .help("in flight the robot is free: give the phase `com = [...]` or `base_position = [...]`"));
    }
    Ok(stance_foot)
}

/// `[robot.limits]`: each given value checked (μ ≥ 0, the normal fraction in [0, 1), the
/// spring's minimum ≥ 0, all finite), the others at their defaults.
fn lower_limits(source: &Source, r: &RobotSection) -> Result<ContactLimits, Diagnostic> {
    let mut out = ContactLimits::DEFAULT;
    let Some(l) = &r.limits else {
        return Ok(out);
    };
    let l = l.get_ref();
    let fields: [(&Option<Spanned<f64>>, &mut f64, f64, &str, &str); 3] = [
        (
            &l.friction,
            &mut out.friction,
            f64::INFINITY,
            "friction",
            "a friction coefficient μ ≥ 0, e.g. friction = 0.8",
        ),
        (
            &l.min_normal_fraction,
            &mut out.min_normal_fraction,
            1.0,
            "min_normal_fraction",
            "a fraction of the weight in [0, 1), e.g. min_normal_fraction = 0.05",
        ),
        (
            &l.min_spring,
            &mut out.min_spring,
            f64::INFINITY,
            "min_spring",
            "a length ≥ 0 in the spring coordinate's unit, e.g. min_spring = 0.3",
        ),
    ];
    for (given, slot, upper, name, help) in fields {
        if let Some(v) = given {
            let x = *v.get_ref();
            if !(x.is_finite() && x >= 0.0 && x < upper) {
                return Err(source
                    .error(v.span(), format!("`{name}` cannot be {x}"))
                    .help(help));
            }
            *slot = x;
        }
    }
    Ok(out)
}

/// `model_error`: parameter index and positive, finite factor of each entry.
fn lower_model_error(
    scope: &RobotScope<'_>,
    r: &RobotSection,
) -> Result<Vec<(usize, f64)>, Diagnostic> {
    let source = scope.source;
    let param_names: Vec<&str> = scope.params.iter().map(|p| p.name.as_str()).collect();
    let mut model_error = Vec::new();
    if let Some(me) = &r.model_error {
        for (name, factor) in me.get_ref() {
            let i = find_index(source, &param_names, name, "parameter")?;
            let f = *factor.get_ref();
            if !(f.is_finite() && f > 0.0) {
                return Err(source
                    .error(
                        factor.span(),
                        format!("a model error factor must be positive and finite, found {f}"),
                    )
                    .help(
                        "for example model_error = { m = 1.1 } for a 10 % heavier `m` in the plant",
                    ));
            }
            model_error.push((i, f));
        }
    }
    Ok(model_error)
}

/// The `[robot.gait]` table, lowered.
struct Gait {
    pose: Vec<Option<ExprId>>,
    default_speed: Option<f64>,
    passive: bool,
    symbols: [ExprId; 2],
}

/// The `[robot.gait]` table: whether there is a passive gait, the default speed, and the
/// touchdown pose per stance coordinate, in the parameters, `alpha` and `pi`.
fn lower_gait(
    scope: &RobotScope<'_>,
    r: &RobotSection,
    stance_coords: &[&str],
    arena: &mut Arena,
) -> Result<Gait, Diagnostic> {
    let source = scope.source;
    let alpha = arena.symbol("robot.alpha", "alpha", SymbolKind::Free);
    let pi = arena.symbol("robot.pi", "pi", SymbolKind::Free);
    let mut gait = Gait {
        pose: vec![None; stance_coords.len()],
        default_speed: None,
        passive: true,
        symbols: [alpha, pi],
    };
    let Some(g) = &r.gait else {
        return Ok(gait);
    };
    gait.passive = g.get_ref().passive.unwrap_or(true);
    if let Some(v) = &g.get_ref().speed {
        let s = *v.get_ref();
        if !(s.is_finite() && s >= 0.0) {
            return Err(source.error(
                v.span(),
                format!("the default gait speed must be finite and not negative, found {s}"),
            ));
        }
        gait.default_speed = Some(s);
    }
    let mut names = MapScope {
        names: scope.param_scope.names.clone(),
    };
    names.names.push(("alpha".into(), alpha));
    names.names.push(("pi".into(), pi));
    for (coord, e) in g.get_ref().pose.get_ref() {
        let i = find_index(source, stance_coords, coord, "stance coordinate")?;
        let text = crate::lower::expr_text(source, e)?;
        gait.pose[i] = Some(parse_expression(source, &text, arena, &mut names)?);
    }
    Ok(gait)
}

fn option_tokens<T: quote::ToTokens>(v: Option<T>) -> TokenStream {
    match v {
        Some(v) => quote!(Some(#v)),
        None => quote!(None),
    }
}

/// The bodies of the `Robot` impl's functions: `seed_pose`, `gravity` and `foot_length`.
struct RobotBodies {
    pose: TokenStream,
    gravity: TokenStream,
    foot: TokenStream,
}

/// [`RobotBodies`], emitted with the model's hoisting (their parameter-only parts become
/// coefficients of `Model`).
fn robot_bodies(model: &Model, roles: &RobotRoles, em: &mut Emitter<'_>) -> RobotBodies {
    let ns = model.phases[roles.stance].coords.len();
    em.bind(roles.pose_symbols[0], quote!(alpha));
    em.bind(roles.pose_symbols[1], quote!(::core::f64::consts::PI));
    let roots: Vec<ExprId> = roles.pose.iter().flatten().copied().collect();
    em.prepare(&roots);
    let vals: Vec<TokenStream> = roles
        .pose
        .iter()
        .map(|e| match e {
            Some(e) => em.expr(*e),
            None => quote!(0.0),
        })
        .collect();
    let s = em.take_statements();
    let pose = quote!(#(#s)* SVector::<f64, #ns>::from_column_slice(&[#(#vals),*]));
    em.prepare(&[model.gravity]);
    let g = em.expr(model.gravity);
    let s = em.take_statements();
    let gravity = quote!(#(#s)* #g);
    let foot = match roles.foot_length {
        Some(e) => {
            em.prepare(&[e]);
            let f = em.expr(e);
            let s = em.take_statements();
            quote!(#(#s)* Some(#f))
        }
        None => quote!(None),
    };
    RobotBodies {
        pose,
        gravity,
        foot,
    }
}

/// The value of the robot's `ROLES` constant.
fn roles_tokens(model: &Model, roles: &RobotRoles, rt: &TokenStream) -> TokenStream {
    let (st, fl) = (&model.phases[roles.stance], &model.phases[roles.flight]);
    let fall = roles.fall_point;
    let foot = roles.stance_foot;
    let com = model.points.len();
    let spring = option_tokens(roles.spring);
    let ankle = option_tokens(roles.ankle_torque);
    let speed = option_tokens(roles.default_speed);
    let passive = roles.passive_gait;
    let me: Vec<TokenStream> = roles
        .model_error
        .iter()
        .map(|(i, f)| {
            let n = model.params[*i].name.as_str();
            quote!((#n, #f))
        })
        .collect();
    let torque = |ph: &crate::lower::Phase| -> Vec<bool> {
        ph.inputs
            .iter()
            .map(|&i| model.actuators[i].kind == "torque")
            .collect()
    };
    let (stance_torque, flight_torque) = (torque(st), torque(fl));
    let limit = |ph: &crate::lower::Phase| -> Vec<TokenStream> {
        ph.inputs
            .iter()
            .map(|&i| match model.actuators[i].limit {
                l if l.is_finite() => quote!(#l),
                _ => quote!(f64::INFINITY),
            })
            .collect()
    };
    let (stance_limits, flight_limits) = (limit(st), limit(fl));
    let ContactLimits {
        friction,
        min_normal_fraction,
        min_spring,
    } = roles.limits;
    quote! {
        #rt::codegen_api::Roles {
            fall_point: #fall,
            stance_foot: #foot,
            com: #com,
            spring: #spring,
            ankle_torque: #ankle,
            stance_torque: &[#(#stance_torque),*],
            flight_torque: &[#(#flight_torque),*],
            stance_limits: &[#(#stance_limits),*],
            flight_limits: &[#(#flight_limits),*],
            friction: #friction,
            min_normal_fraction: #min_normal_fraction,
            min_spring: #min_spring,
            default_speed: #speed,
            passive_gait: #passive,
            model_error: &[#(#me),*],
        }
    }
}

/// The model's `Robot` type and its impl of `#rt::codegen_api::Robot`.
pub fn emit(
    model: &Model,
    roles: &RobotRoles,
    arena: &mut Arena,
    hoist: &mut Hoist,
    param_mask: u128,
    rt: &TokenStream,
) -> TokenStream {
    let (st, fl) = (&model.phases[roles.stance], &model.phases[roles.flight]);
    let (ns, us, nf, uf) = (
        st.coords.len(),
        st.inputs.len(),
        fl.coords.len(),
        fl.inputs.len(),
    );
    let stance_mod = ident(&st.name);
    let flight_mod = ident(&fl.name);
    let takeoff_mod = ident(&model.events[roles.takeoff].name);
    let touchdown_mod = ident(&model.events[roles.touchdown].name);
    let roles_value = roles_tokens(model, roles, rt);
    let RobotBodies {
        pose: pose_body,
        gravity: gravity_body,
        foot: foot_body,
    } = robot_bodies(
        model,
        roles,
        &mut Emitter::new(arena, hoist, param_mask, true),
    );
    quote! {
        /// This model as a running robot: its stance and flight phases, takeoff and
        /// touchdown events, and the roles its `[robot]` table declares.
        #[derive(Clone, Copy, Debug, Default)]
        pub struct Robot;

        impl #rt::codegen_api::Robot<#ns, #us, #nf, #uf> for Robot {
            type Model = Model;
            type Stance = #stance_mod::Phase;
            type Flight = #flight_mod::Phase;
            type Takeoff = #takeoff_mod::Event;
            type Touchdown = #touchdown_mod::Event;
            const NAME: &'static str = NAME;
            const ROLES: #rt::codegen_api::Roles = #roles_value;
            fn seed_pose(model: &Model, alpha: f64) -> SVector<f64, #ns> {
                let c = &model.c;
                #pose_body
            }
            fn gravity(model: &Model) -> f64 {
                let c = &model.c;
                #gravity_body
            }
            fn foot_length(model: &Model) -> Option<f64> {
                let c = &model.c;
                #foot_body
            }
        }

        /// The hybrid simulator of this robot.
        pub type Hybrid = #rt::codegen_api::Hybrid<Robot, #ns, #us, #nf, #uf>;
        /// The Poincaré map of this robot.
        pub type PoincareMap<'a> = #rt::codegen_api::PoincareMap<'a, Robot, #ns, #us, #nf, #uf>;
        /// A recorded trajectory of this robot.
        pub type Trajectory<'a> = #rt::codegen_api::Trajectory<'a, Robot, #ns, #us, #nf, #uf>;
    }
}
