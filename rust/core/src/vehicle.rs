//! Vehicle models as data: a TOML parameter file, validated on load (docs/model.md section 2).
//!
//! The 3-DOF horizontal-plane model is
//! `M nu_r_dot = [X, Y, N] + tau_d` with
//! `M = [[m - X_udot, 0, 0], [0, m - Y_vdot, -Y_rdot], [0, -N_vdot, Izz - N_rdot]]` and
//! ```text
//! X = X_u|u| u|u| + X_u u + (X_vr + m) v r + X_rr r^2 + tau_X
//! Y = Y_v|v| v|v| + Y_v v + Y_r|r| r|r| + Y_uv u v + (Y_ur - m) u r + Y_uudr u^2 d + Y_d d
//! N = N_v|v| v|v| + N_r r + N_r|r| r|r| + N_uv u v + N_ur u r + N_uudr u^2 d + N_d d
//! ```
//! The linear damping terms `X_u, Y_v, N_r` and the direct actuator terms `Y_d, N_d`
//! (thruster-steered vehicles) are optional and default to 0, which is exactly the model of
//! docs/model.md section 2.

use serde::Deserialize;

use crate::error::{Error, Result};
use crate::Real;

/// Built-in vehicle files: (name, TOML text).
pub const BUILTIN_VEHICLES: &[(&str, &str)] = &[
    ("remus100", include_str!("../vehicles/remus100.toml")),
    ("bluerov2_heavy", include_str!("../vehicles/bluerov2_heavy.toml")),
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RigidBody {
    m: Real,
    #[serde(rename = "Izz")]
    izz: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct AddedMass {
    X_udot: Real,
    Y_vdot: Real,
    Y_rdot: Real,
    N_vdot: Real,
    N_rdot: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct Surge {
    #[serde(default)]
    X_u: Real,
    X_uu: Real,
    X_vr: Real,
    X_rr: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct Sway {
    #[serde(default)]
    Y_v: Real,
    Y_vv: Real,
    Y_rr: Real,
    Y_uv: Real,
    Y_ur: Real,
    Y_uudr: Real,
    #[serde(default)]
    Y_d: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct Yaw {
    #[serde(default)]
    N_r: Real,
    N_vv: Real,
    N_rr: Real,
    N_uv: Real,
    N_ur: Real,
    N_uudr: Real,
    #[serde(default)]
    N_d: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Actuators {
    rudder_limit_deg: Option<Real>,
    yaw_input_limit: Option<Real>,
    rudder_sign: Real,
    surge_force_limit: Real,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VehicleFile {
    name: String,
    #[serde(default)]
    description: String,
    rigid_body: RigidBody,
    added_mass: AddedMass,
    surge: Surge,
    sway: Sway,
    yaw: Yaw,
    actuators: Actuators,
}

/// A validated vehicle: coefficients (docs/model.md section 2 names) plus the derived inverse mass
/// matrix used by the integrator.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(non_snake_case, missing_docs)]
pub struct Vehicle {
    /// Vehicle name.
    pub name: String,
    /// Free-text description.
    pub description: String,
    pub m: Real,
    pub Izz: Real,
    pub X_udot: Real,
    pub Y_vdot: Real,
    pub Y_rdot: Real,
    pub N_vdot: Real,
    pub N_rdot: Real,
    pub X_u: Real,
    pub X_uu: Real,
    pub X_vr: Real,
    pub X_rr: Real,
    pub Y_v: Real,
    pub Y_vv: Real,
    pub Y_rr: Real,
    pub Y_uv: Real,
    pub Y_ur: Real,
    pub Y_uudr: Real,
    pub Y_d: Real,
    pub N_r: Real,
    pub N_vv: Real,
    pub N_rr: Real,
    pub N_uv: Real,
    pub N_ur: Real,
    pub N_uudr: Real,
    pub N_d: Real,
    /// Limit of the yaw input `d` (rad for a rudder).
    pub yaw_input_limit: Real,
    /// `d = clip(rudder_sign * o)`: -1 when a positive rudder gives a negative yaw moment.
    pub rudder_sign: Real,
    /// Limit of the surge force `tau_X` (N).
    pub surge_force_limit: Real,
    /// `1 / (m - X_udot)`.
    pub inv_m11: Real,
    /// Inverse of the sway-yaw block `[[m - Y_vdot, -Y_rdot], [-N_vdot, Izz - N_rdot]]`,
    /// row-major.
    pub inv_m2: [Real; 4],
}

impl Vehicle {
    /// A built-in vehicle by name (`remus100`, `bluerov2_heavy`).
    pub fn builtin(name: &str) -> Result<Vehicle> {
        let (_, text) = BUILTIN_VEHICLES.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            let names: Vec<_> = BUILTIN_VEHICLES.iter().map(|(n, _)| *n).collect();
            Error::config("<builtin>", "vehicle", format!("unknown vehicle `{name}` (built-in: {})", names.join(", ")))
        })?;
        Vehicle::from_toml(text, &format!("<builtin {name}>"))
    }

    /// Load a vehicle file.
    pub fn load(path: &str) -> Result<Vehicle> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io { path: path.to_string(), msg: e.to_string() })?;
        Vehicle::from_toml(&text, path)
    }

    /// A built-in name or a file path.
    pub fn resolve(name_or_path: &str, base_dir: Option<&std::path::Path>) -> Result<Vehicle> {
        if BUILTIN_VEHICLES.iter().any(|(n, _)| *n == name_or_path) {
            return Vehicle::builtin(name_or_path);
        }
        let p = std::path::Path::new(name_or_path);
        let full = match base_dir {
            Some(d) if p.is_relative() => d.join(p),
            _ => p.to_path_buf(),
        };
        if !full.exists() {
            let names: Vec<_> = BUILTIN_VEHICLES.iter().map(|(n, _)| *n).collect();
            return Err(Error::config(
                "<vehicle>",
                "vehicle",
                format!("`{name_or_path}` is neither a built-in vehicle ({}) nor an existing file", names.join(", ")),
            ));
        }
        Vehicle::load(&full.to_string_lossy())
    }

    /// Steady surge speed under the full surge force (`surge_force_limit`) against the surge
    /// damping `X_u|u| u|u| + X_u u` (m/s; infinite without surge damping): the fastest the
    /// vehicle can go through the water.
    pub fn top_speed(&self) -> Real {
        let (a, b, tau) = (-self.X_uu, -self.X_u, self.surge_force_limit.abs());
        if a > 0.0 {
            (-b + (b * b + 4.0 * a * tau).sqrt()) / (2.0 * a)
        } else if b > 0.0 {
            tau / b
        } else {
            Real::INFINITY
        }
    }

    /// Eigenvalues `(re, im)` of the Jacobian of `nu_r_dot = M^-1 (D(nu_r) nu_r + ...)` at
    /// straight running `nu_r = (u, 0, 0)`, zero yaw input: the surge one
    /// `(2 X_u|u| |u| + X_u) / (m - X_udot)` and the two of the sway-yaw block
    /// `M2^-1 [[Y_v + Y_uv u, (Y_ur - m) u], [N_uv u, N_r + N_ur u]]` (docs/CONVENTIONS.md,
    /// "Integration step"). The kinematic states add zero eigenvalues.
    pub fn straight_running_eigenvalues(&self, u: Real) -> [(Real, Real); 3] {
        let surge = (self.inv_m11 * (2.0 * self.X_uu * u.abs() + self.X_u), 0.0);
        let d = [self.Y_v + self.Y_uv * u, (self.Y_ur - self.m) * u, self.N_uv * u, self.N_r + self.N_ur * u];
        let [i11, i12, i21, i22] = self.inv_m2;
        let a = [i11 * d[0] + i12 * d[2], i11 * d[1] + i12 * d[3], i21 * d[0] + i22 * d[2], i21 * d[1] + i22 * d[3]];
        let half_tr = 0.5 * (a[0] + a[3]);
        let det = a[0] * a[3] - a[1] * a[2];
        let disc = half_tr * half_tr - det;
        let (l1, l2) = if disc >= 0.0 {
            ((half_tr + disc.sqrt(), 0.0), (half_tr - disc.sqrt(), 0.0))
        } else {
            ((half_tr, (-disc).sqrt()), (half_tr, -(-disc).sqrt()))
        };
        [surge, l1, l2]
    }

    /// The largest step `h` (s) for which classical RK4 is stable on the vehicle's dynamics
    /// linearised at straight running at every surge speed up to `u_max` (capped at
    /// [`Vehicle::top_speed`]): `|R(lambda h)| <= 1` for each damped eigenvalue `lambda` of
    /// [`Vehicle::straight_running_eigenvalues`] at speed 0 and at the cap, with
    /// `R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24` (2.785 / |lambda| for a real one). Eigenvalues
    /// with `re >= 0` (motion that grows or is undamped in the model itself) set no bound.
    pub fn rk4_max_step(&self, u_max: Real) -> Real {
        let u = u_max.abs().min(self.top_speed());
        let mut best = Real::INFINITY;
        for speed in [0.0, u] {
            for lam in self.straight_running_eigenvalues(speed) {
                best = best.min(rk4_ray_limit(lam));
            }
        }
        best
    }

    /// Parse and validate TOML text; `source` names the file in error messages.
    pub fn from_toml(text: &str, source: &str) -> Result<Vehicle> {
        let f: VehicleFile = toml::from_str(text).map_err(|e| Error::Parse { source_name: source.to_string(), msg: e.to_string() })?;
        let a = &f.actuators;
        let limit = match (a.rudder_limit_deg, a.yaw_input_limit) {
            (Some(deg), None) => deg.to_radians(),
            (None, Some(l)) => l,
            (Some(_), Some(_)) => {
                return Err(Error::config(source, "actuators", "give either `rudder_limit_deg` or `yaw_input_limit`, not both"))
            }
            (None, None) => return Err(Error::config(source, "actuators.rudder_limit_deg", "missing (or give `yaw_input_limit`)")),
        };
        let v = Vehicle {
            name: f.name,
            description: f.description,
            m: f.rigid_body.m,
            Izz: f.rigid_body.izz,
            X_udot: f.added_mass.X_udot,
            Y_vdot: f.added_mass.Y_vdot,
            Y_rdot: f.added_mass.Y_rdot,
            N_vdot: f.added_mass.N_vdot,
            N_rdot: f.added_mass.N_rdot,
            X_u: f.surge.X_u,
            X_uu: f.surge.X_uu,
            X_vr: f.surge.X_vr,
            X_rr: f.surge.X_rr,
            Y_v: f.sway.Y_v,
            Y_vv: f.sway.Y_vv,
            Y_rr: f.sway.Y_rr,
            Y_uv: f.sway.Y_uv,
            Y_ur: f.sway.Y_ur,
            Y_uudr: f.sway.Y_uudr,
            Y_d: f.sway.Y_d,
            N_r: f.yaw.N_r,
            N_vv: f.yaw.N_vv,
            N_rr: f.yaw.N_rr,
            N_uv: f.yaw.N_uv,
            N_ur: f.yaw.N_ur,
            N_uudr: f.yaw.N_uudr,
            N_d: f.yaw.N_d,
            yaw_input_limit: limit,
            rudder_sign: a.rudder_sign,
            surge_force_limit: a.surge_force_limit,
            inv_m11: 0.0,
            inv_m2: [0.0; 4],
        };
        v.validated(source)
    }

    fn validated(mut self, source: &str) -> Result<Vehicle> {
        if self.name.trim().is_empty() {
            return Err(Error::config(source, "name", "must not be empty"));
        }
        for (field, value) in self.params() {
            if !value.is_finite() {
                return Err(Error::config(source, &section_of(field), format!("must be finite, got {value}")));
            }
            if value.abs() > 1e9 {
                return Err(Error::config(source, &section_of(field), format!("magnitude {value:e} is not physical (limit 1e9)")));
            }
        }
        let pos = |field: &str, v: Real| -> Result<()> {
            if v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(source, &section_of(field), format!("must be positive, got {v}")))
            }
        };
        pos("m", self.m)?;
        pos("Izz", self.Izz)?;
        pos("rudder_limit", self.yaw_input_limit)?;
        pos("surge_force_limit", self.surge_force_limit)?;
        if self.rudder_sign != 1.0 && self.rudder_sign != -1.0 {
            return Err(Error::config(source, "actuators.rudder_sign", format!("must be 1 or -1, got {}", self.rudder_sign)));
        }
        let m11 = self.m - self.X_udot;
        if m11 <= 0.0 {
            return Err(Error::config(source, "added_mass.X_udot", format!("m - X_udot = {m11} must be positive")));
        }
        let m2 = self.mass_sway_yaw();
        let (a, d) = (m2[(0, 0)], m2[(1, 1)]);
        if a <= 0.0 || d <= 0.0 {
            return Err(Error::config(source, "added_mass", "the diagonal of the mass matrix (m - Y_vdot, Izz - N_rdot) must be positive"));
        }
        let det = m2.determinant();
        let inv = m2.try_inverse().filter(|_| det.abs() > 1e-9 * (a * d).abs());
        let Some(inv) = inv else {
            return Err(Error::config(source, "added_mass", format!("the mass matrix is singular (sway-yaw determinant {det:e})")));
        };
        if self.Y_uudr == 0.0 && self.N_uudr == 0.0 && self.Y_d == 0.0 && self.N_d == 0.0 {
            return Err(Error::config(source, "yaw.N_uudr", "the vehicle has no yaw actuation (N_uudr, N_d, Y_uudr and Y_d are all 0)"));
        }
        self.inv_m11 = 1.0 / m11;
        self.inv_m2 = [inv[(0, 0)], inv[(0, 1)], inv[(1, 0)], inv[(1, 1)]];
        Ok(self)
    }

    /// The sway-yaw block of the mass matrix `M = M_RB + M_A` (rigid body plus added mass,
    /// docs/model.md section 2): `[[m - Y_vdot, -Y_rdot], [-N_vdot, Izz - N_rdot]]` (the surge
    /// row is decoupled: `m - X_udot`). Its inverse ([`Vehicle::inv_m2`]) is nalgebra's 2x2
    /// closed form, the cofactors over the determinant.
    pub fn mass_sway_yaw(&self) -> nalgebra::Matrix2<Real> {
        nalgebra::Matrix2::new(self.m - self.Y_vdot, -self.Y_rdot, -self.N_vdot, self.Izz - self.N_rdot)
    }

    /// All coefficients by name (the names of docs/model.md section 2, `rudder_limit` in rad).
    pub fn params(&self) -> Vec<(&'static str, Real)> {
        vec![
            ("m", self.m),
            ("Izz", self.Izz),
            ("X_udot", self.X_udot),
            ("Y_vdot", self.Y_vdot),
            ("Y_rdot", self.Y_rdot),
            ("N_vdot", self.N_vdot),
            ("N_rdot", self.N_rdot),
            ("X_u", self.X_u),
            ("X_uu", self.X_uu),
            ("X_vr", self.X_vr),
            ("X_rr", self.X_rr),
            ("Y_v", self.Y_v),
            ("Y_vv", self.Y_vv),
            ("Y_rr", self.Y_rr),
            ("Y_uv", self.Y_uv),
            ("Y_ur", self.Y_ur),
            ("Y_uudr", self.Y_uudr),
            ("Y_d", self.Y_d),
            ("N_r", self.N_r),
            ("N_vv", self.N_vv),
            ("N_rr", self.N_rr),
            ("N_uv", self.N_uv),
            ("N_ur", self.N_ur),
            ("N_uudr", self.N_uudr),
            ("N_d", self.N_d),
            ("rudder_limit", self.yaw_input_limit),
            ("rudder_sign", self.rudder_sign),
            ("surge_force_limit", self.surge_force_limit),
        ]
    }

    /// The vehicle as TOML text in the file format (round-trips through [`Vehicle::from_toml`]).
    pub fn to_toml(&self) -> String {
        format!(
            "name = {:?}\ndescription = {:?}\n\n[rigid_body]\nm = {:?}\nIzz = {:?}\n\n[added_mass]\nX_udot = {:?}\nY_vdot = {:?}\nY_rdot = {:?}\nN_vdot = {:?}\nN_rdot = {:?}\n\n[surge]\nX_u = {:?}\nX_uu = {:?}\nX_vr = {:?}\nX_rr = {:?}\n\n[sway]\nY_v = {:?}\nY_vv = {:?}\nY_rr = {:?}\nY_uv = {:?}\nY_ur = {:?}\nY_uudr = {:?}\nY_d = {:?}\n\n[yaw]\nN_r = {:?}\nN_vv = {:?}\nN_rr = {:?}\nN_uv = {:?}\nN_ur = {:?}\nN_uudr = {:?}\nN_d = {:?}\n\n[actuators]\nyaw_input_limit = {:?}\nrudder_sign = {:?}\nsurge_force_limit = {:?}\n",
            self.name, self.description, self.m, self.Izz, self.X_udot, self.Y_vdot, self.Y_rdot, self.N_vdot, self.N_rdot,
            self.X_u, self.X_uu, self.X_vr, self.X_rr, self.Y_v, self.Y_vv, self.Y_rr, self.Y_uv, self.Y_ur, self.Y_uudr,
            self.Y_d, self.N_r, self.N_vv, self.N_rr, self.N_uv, self.N_ur, self.N_uudr, self.N_d, self.yaw_input_limit,
            self.rudder_sign, self.surge_force_limit
        )
    }
}

/// `|R(z)|^2` of classical RK4, `R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`, for `z = (re, im)`.
fn rk4_gain2((re, im): (Real, Real)) -> Real {
    // Horner: R = 1 + z (1 + z (1/2 + z (1/6 + z / 24)))
    let mul = |(a, b): (Real, Real), (c, d): (Real, Real)| (a * c - b * d, a * d + b * c);
    let mut p = (1.0 / 24.0, 0.0);
    for c in [1.0 / 6.0, 0.5, 1.0, 1.0] {
        p = mul(p, (re, im));
        p.0 += c;
    }
    p.0 * p.0 + p.1 * p.1
}

/// The largest `h` with `|R(lambda h)| <= 1` along the ray of `lambda` (infinite for
/// `re(lambda) >= 0`), by doubling then 60 bisections.
fn rk4_ray_limit(lam: (Real, Real)) -> Real {
    if lam.0 >= 0.0 || lam.0.is_nan() {
        return Real::INFINITY;
    }
    let at = |h: Real| rk4_gain2((lam.0 * h, lam.1 * h)) <= 1.0;
    let mut hi = 1.0 / (lam.0 * lam.0 + lam.1 * lam.1).sqrt();
    let mut lo = 0.0;
    while at(hi) {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if at(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Dotted file field of a coefficient name, for error messages.
fn section_of(field: &str) -> String {
    let section = match field {
        "m" | "Izz" => "rigid_body",
        "X_udot" | "Y_vdot" | "Y_rdot" | "N_vdot" | "N_rdot" => "added_mass",
        f if f.starts_with('X') => "surge",
        f if f.starts_with('Y') => "sway",
        f if f.starts_with('N') => "yaw",
        "rudder_limit" => return "actuators.rudder_limit_deg".into(),
        _ => "actuators",
    };
    format!("{section}.{field}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rk4_step_bound() {
        // a real eigenvalue: the real-axis limit 2.785 / |lambda|
        let h = rk4_ray_limit((-10.0, 0.0));
        assert!((h * 10.0 - 2.785_293_563).abs() < 1e-6, "{h}");
        // imaginary axis of the left half-plane side: 2 sqrt(2) / |lambda|
        assert!((rk4_ray_limit((-1e-12, 1.0)) - 8f64.sqrt()).abs() < 1e-3);
        assert_eq!(rk4_ray_limit((0.5, 1.0)), Real::INFINITY);
        let remus = Vehicle::builtin("remus100").unwrap();
        let blue = Vehicle::builtin("bluerov2_heavy").unwrap();
        assert!((remus.top_speed() - (20.0f64 / 1.62).sqrt()).abs() < 1e-12);
        let h_remus = remus.rk4_max_step(2.0);
        assert!(h_remus > 0.1 && h_remus < 1.0, "{h_remus}");
        // BlueROV2 cannot go faster than its thrust allows, whatever the commanded speed
        let h_blue = blue.rk4_max_step(20.0);
        assert_eq!(h_blue, blue.rk4_max_step(blue.top_speed()));
        assert!(h_blue > 0.1, "{h_blue}");
    }

    #[test]
    fn builtins_load_and_round_trip() {
        for (name, _) in BUILTIN_VEHICLES {
            let v = Vehicle::builtin(name).unwrap();
            let again = Vehicle::from_toml(&v.to_toml(), "<rt>").unwrap();
            assert_eq!(v, again);
        }
        let r = Vehicle::builtin("remus100").unwrap();
        assert_eq!(r.m, 30.48);
        assert!((r.yaw_input_limit - 13.6f64.to_radians()).abs() < 1e-15);
        // inverse mass matrix really is the inverse
        let (a, b, c, d) = (r.m - r.Y_vdot, -r.Y_rdot, -r.N_vdot, r.Izz - r.N_rdot);
        let i = r.inv_m2;
        assert!((i[0] * a + i[1] * c - 1.0).abs() < 1e-14 && (i[0] * b + i[1] * d).abs() < 1e-14);
        assert!((i[2] * a + i[3] * c).abs() < 1e-14 && (i[2] * b + i[3] * d - 1.0).abs() < 1e-14);
    }

    fn remus_with(from: &str, to: &str) -> String {
        let text = BUILTIN_VEHICLES[0].1;
        assert!(text.contains(from), "{from}");
        text.replacen(from, to, 1)
    }

    #[test]
    fn invalid_files_name_the_field() {
        let cases = [
            ("m = 30.48", "m = -1.0", "rigid_body.m"),
            ("Izz = 3.45", "Izz = 0.0", "rigid_body.Izz"),
            ("Y_vv = -1310.0", "Y_vv = nan", "sway.Y_vv"),
            ("N_uv = -24.0", "N_uv = 1e300", "yaw.N_uv"),
            ("rudder_sign = -1.0", "rudder_sign = 0.5", "actuators.rudder_sign"),
            ("surge_force_limit = 20.0", "surge_force_limit = -20.0", "actuators.surge_force_limit"),
            ("X_udot = -0.93", "X_udot = 40.0", "added_mass.X_udot"),
        ];
        for (from, to, field) in cases {
            let err = Vehicle::from_toml(&remus_with(from, to), "bad.toml").unwrap_err();
            match &err {
                Error::Config { source_name, field: f, .. } => {
                    assert_eq!(source_name, "bad.toml");
                    assert_eq!(f, field, "{err}");
                }
                other => panic!("unexpected {other:?}"),
            }
        }
        // singular mass matrix: m - Y_vdot = 1, Izz - N_rdot = 1, off-diagonal 1 and 1
        let text = remus_with("Y_vdot = -35.5", "Y_vdot = 29.48")
            .replacen("Y_rdot = 1.93", "Y_rdot = -1.0", 1)
            .replacen("N_vdot = 1.93", "N_vdot = -1.0", 1)
            .replacen("N_rdot = -4.88", "N_rdot = 2.45", 1);
        let err = Vehicle::from_toml(&text, "sing.toml").unwrap_err();
        assert!(err.to_string().contains("singular"), "{err}");
        // missing field, wrong type, unknown field: parse errors naming the key
        let no_izz: Vec<&str> = BUILTIN_VEHICLES[0].1.lines().filter(|l| !l.starts_with("Izz")).collect();
        let err = Vehicle::from_toml(&no_izz.join("\n"), "x.toml").unwrap_err();
        assert!(err.to_string().contains("Izz"), "{err}");
        let err = Vehicle::from_toml(&remus_with("m = 30.48", "m = \"heavy\""), "x.toml").unwrap_err();
        assert!(err.to_string().contains("x.toml"), "{err}");
        let err = Vehicle::from_toml(&remus_with("m = 30.48", "m = 30.48\nmass = 2.0"), "x.toml").unwrap_err();
        assert!(err.to_string().contains("mass"), "{err}");
    }
}
