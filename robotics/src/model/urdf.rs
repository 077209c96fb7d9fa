//! URDF loading (through `urdf-rs`) with `package://` URIs resolved inside user-given roots.
//!
//! The text is first read with `roxmltree`, which reports malformed XML with a position, and checked
//! for what `urdf-rs` would choke on, accept silently or reject without naming the element: nesting
//! deeper than [`MAX_XML_DEPTH`] (before `urdf-rs`, whose recursive parser would overflow the stack),
//! unknown joint types, numbers that are not finite (`nan`, `inf`, `1e400`) or not numbers at all,
//! each named by line, element and attribute; links without `<inertial>` (which `urdf-rs` replaces
//! by zero mass). Inertias must be positive semi-definite. What stride handles in a simpler way than
//! the file says (a `<mimic>` joint moves independently) or does not need (a collision mesh that is
//! missing, escapes the package roots, or is of an unsupported format) is a [`ModelWarning`] kept in
//! [`RobotModel::warnings`]: the kinematic model still loads, as with Pinocchio, and collision
//! checks skip that geometry.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::description::{
    CollisionDesc, DescJointType, GeometryShape, InertialDesc, JointDesc, LinkDesc,
    RobotDescription,
};
use super::{ModelError, ModelWarning, RobotModel, RootJoint};

/// Deepest XML nesting accepted in a URDF or SRDF (a URDF needs 4 or 5 levels). Checked before the
/// URDF parser runs: it recurses once per level.
pub const MAX_XML_DEPTH: usize = 64;
/// Largest URDF, SRDF or mesh file read (bytes); checked before reading.
pub const MAX_FILE_BYTES: u64 = 256 << 20;

/// Resolves mesh URIs, inside the given roots only:
///
/// - `package://NAME/rest`: for each root `R`, `R/NAME/rest`, then `R/rest` when `R` itself is named
///   `NAME`; then, when [`PackageResolver::search_from`] is set (the URDF's folder), its nearest
///   ancestor that is named `NAME` or holds a folder `NAME`. `rest` may not leave the package
///   (`package://p/../../etc/passwd` is refused).
/// - `file:///abs` and absolute paths: accepted inside a root or the URDF's folder.
/// - relative paths: relative to the URDF's folder, accepted inside it, its parent folder (the
///   usual `../meshes` layout) or a root.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PackageResolver {
    /// Package roots, tried in order.
    pub roots: Vec<PathBuf>,
    /// A folder whose ancestors are searched for the package of a `package://` URI (the URDF's
    /// folder); `None`: the roots only.
    #[serde(default)]
    pub search_from: Option<PathBuf>,
}

/// Why a mesh URI gave no file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MeshLookup {
    /// No candidate exists.
    Missing {
        /// The paths tried.
        tried: Vec<PathBuf>,
    },
    /// The URI points outside the package roots.
    Escapes {
        /// What is wrong.
        reason: String,
    },
}

impl std::fmt::Display for MeshLookup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Missing { tried } if tried.is_empty() => write!(
                f,
                "not found (no package root or ancestor folder holds its package: give --package-root DIR)"
            ),
            Self::Missing { tried } => write!(f, "not found (looked at {tried:?})"),
            Self::Escapes { reason } => f.write_str(reason),
        }
    }
}

/// `p` with `.` and `..` resolved lexically; `None` if a `..` climbs above the start of a relative
/// path (or above the root of an absolute one).
fn normalized(p: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    let mut depth = 0usize;
    for c in p.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => out.push(c.as_os_str()),
            Component::CurDir => {}
            Component::ParentDir => {
                if depth == 0 {
                    return None;
                }
                out.pop();
                depth -= 1;
            }
            Component::Normal(n) => {
                out.push(n);
                depth += 1;
            }
        }
    }
    Some(out)
}

/// The absolute, normalized form of a folder (for containment tests).
fn absolute_dir(p: &Path) -> Option<PathBuf> {
    std::path::absolute(p).ok().and_then(|a| normalized(&a))
}

impl PackageResolver {
    /// A resolver with these roots.
    pub fn new<P: Into<PathBuf>>(roots: impl IntoIterator<Item = P>) -> Self {
        Self {
            roots: roots.into_iter().map(Into::into).collect(),
            search_from: None,
        }
    }

    /// The same resolver, also searching the ancestors of `dir` for packages.
    pub fn searching_from(mut self, dir: impl Into<PathBuf>) -> Self {
        self.search_from = Some(dir.into());
        self
    }

    /// The candidate paths of a `package://` URI, in the order tried.
    fn package_candidates(&self, pkg: &str, tail: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for r in &self.roots {
            out.push(r.join(pkg).join(tail));
            if r.file_name().is_some_and(|n| n == pkg) {
                out.push(r.join(tail));
            }
        }
        if let Some(start) = self.search_from.as_deref().and_then(absolute_dir) {
            for a in start.ancestors() {
                if a.file_name().is_some_and(|n| n == pkg) {
                    out.push(a.join(tail));
                    break;
                }
                if a.join(pkg).is_dir() {
                    out.push(a.join(pkg).join(tail));
                    break;
                }
            }
        }
        out
    }

    /// Whether `path` (absolute, normalized) lies inside a root, the URDF's folder, or (for a relative
    /// URI) that folder's parent.
    fn inside_roots(&self, path: &Path, base_dir: Option<&Path>, relative: bool) -> bool {
        let mut areas: Vec<PathBuf> = self.roots.iter().filter_map(|r| absolute_dir(r)).collect();
        if let Some(b) = base_dir.and_then(absolute_dir) {
            if relative
                && let Some(parent) = b.parent()
                && parent.parent().is_some()
            {
                areas.push(parent.to_path_buf());
            }
            areas.push(b);
        }
        areas.iter().any(|a| path.starts_with(a))
    }

    /// The first existing file a URI names, inside the roots.
    ///
    /// # Errors
    /// [`MeshLookup::Escapes`] when the URI leaves the package or the roots, [`MeshLookup::Missing`]
    /// with the paths tried.
    pub fn resolve(&self, uri: &str, base_dir: Option<&Path>) -> Result<PathBuf, MeshLookup> {
        let escapes = |reason: String| Err(MeshLookup::Escapes { reason });
        let candidates = if let Some(rest) = uri.strip_prefix("package://") {
            let (pkg, tail) = rest.split_once('/').unwrap_or((rest, ""));
            let tail_path = Path::new(tail.trim_start_matches('/'));
            match normalized(tail_path) {
                Some(t) if !pkg.is_empty() && !tail_path.has_root() => {
                    self.package_candidates(pkg, &t)
                }
                _ => {
                    return escapes(format!(
                        "`{uri}` leaves its package `{pkg}`: refused (package paths resolve inside the package roots only)"
                    ));
                }
            }
        } else {
            let (p, relative) = match uri.strip_prefix("file://") {
                Some(abs) => (PathBuf::from(abs), false),
                None => {
                    let p = PathBuf::from(uri);
                    let rel = p.is_relative();
                    (p, rel)
                }
            };
            let joined = match base_dir {
                Some(b) if p.is_relative() => b.join(&p),
                _ => p,
            };
            let inside = std::path::absolute(&joined)
                .ok()
                .and_then(|a| normalized(&a))
                .filter(|a| self.inside_roots(a, base_dir, relative));
            match inside {
                Some(a) => vec![a],
                None => {
                    return escapes(format!(
                        "`{uri}` is outside the package roots and the URDF's folder: refused (give its folder with --package-root to allow it)"
                    ));
                }
            }
        };
        match candidates.iter().find(|p| p.is_file()) {
            Some(p) => Ok(p.clone()),
            None => Err(MeshLookup::Missing { tried: candidates }),
        }
    }
}

pub(crate) fn read_text(path: &Path) -> Result<String, ModelError> {
    if !path.exists() {
        return Err(ModelError::MissingFile {
            file: path.to_path_buf(),
        });
    }
    let io = |e: std::io::Error| ModelError::Io {
        file: path.to_path_buf(),
        message: e.to_string(),
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(ModelError::Io {
            file: path.to_path_buf(),
            message: format!("{len} bytes, more than the {MAX_FILE_BYTES} a robot file may have"),
        });
    }
    std::fs::read_to_string(path).map_err(io)
}

pub(crate) fn parse_xml<'a>(
    text: &'a str,
    file: &str,
) -> Result<roxmltree::Document<'a>, ModelError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        ModelError::Xml {
            file: file.to_string(),
            line: p.row,
            column: p.col,
            message: e.to_string(),
        }
    })?;
    // roxmltree builds its tree without recursion; the URDF parser does not: bound the depth.
    // Document order: an element's parent is on the stack of open ancestors.
    let mut open: Vec<roxmltree::NodeId> = Vec::new();
    for n in doc.root().descendants().filter(|n| n.is_element()) {
        let parent = n.parent().map(|p| p.id());
        while open.last().is_some_and(|&top| Some(top) != parent) {
            open.pop();
        }
        open.push(n.id());
        if open.len() > MAX_XML_DEPTH {
            let p = doc.text_pos_at(n.range().start);
            return Err(ModelError::Xml {
                file: file.to_string(),
                line: p.row,
                column: p.col,
                message: format!(
                    "elements nested more than {MAX_XML_DEPTH} deep (a robot file needs a handful of levels)"
                ),
            });
        }
    }
    Ok(doc)
}

/// Largest magnitude of a length, angle, mass, inertia or scale in a robot file (joint limits are
/// exempt: files write `1e30` for "unbounded"). Larger finite numbers are no robot and overflow the
/// kinematics (a mass-weighted sum of positions near 1e308 is infinite).
pub const MAX_MAGNITUDE: f64 = 1e6;

/// The numeric attributes the URDF parser reads: element, attribute, number of values.
const NUMERIC_ATTRIBUTES: [(&str, &str, usize); 27] = [
    ("origin", "xyz", 3),
    ("origin", "rpy", 3),
    ("axis", "xyz", 3),
    ("limit", "lower", 1),
    ("limit", "upper", 1),
    ("limit", "effort", 1),
    ("limit", "velocity", 1),
    ("mass", "value", 1),
    ("inertia", "ixx", 1),
    ("inertia", "ixy", 1),
    ("inertia", "ixz", 1),
    ("inertia", "iyy", 1),
    ("inertia", "iyz", 1),
    ("inertia", "izz", 1),
    ("box", "size", 3),
    ("cylinder", "radius", 1),
    ("cylinder", "length", 1),
    ("capsule", "radius", 1),
    ("capsule", "length", 1),
    ("sphere", "radius", 1),
    ("mesh", "scale", 3),
    ("dynamics", "damping", 1),
    ("dynamics", "friction", 1),
    ("mimic", "multiplier", 1),
    ("mimic", "offset", 1),
    ("safety_controller", "soft_lower_limit", 1),
    ("safety_controller", "soft_upper_limit", 1),
];

/// `link name="x"/inertial/mass`: where an element sits, for messages.
fn element_path(n: roxmltree::Node<'_, '_>) -> String {
    let mut parts: Vec<String> = n
        .ancestors()
        .filter(|a| a.is_element() && a.tag_name().name() != "robot")
        .map(|a| match a.attribute("name") {
            Some(name) => format!("{} name=\"{name}\"", a.tag_name().name()),
            None => a.tag_name().name().to_string(),
        })
        .collect();
    parts.reverse();
    parts.join("/")
}

/// What the pre-scan learns that urdf-rs hides.
struct Prescan {
    links_with_inertial: BTreeSet<String>,
    /// Line of each link's `<inertial>`, for messages.
    inertial_lines: BTreeMap<String, u32>,
    warnings: Vec<ModelWarning>,
}

fn prescan(text: &str, file: &str) -> Result<Prescan, ModelError> {
    let doc = parse_xml(text, file)?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(ModelError::InvalidElement {
            file: file.to_string(),
            element: root.tag_name().name().to_string(),
            problem: "the root element must be <robot>".into(),
        });
    }
    let line = |n: roxmltree::Node<'_, '_>| doc.text_pos_at(n.range().start).row;
    // Every number urdf-rs will read, checked here so that the error names line, element and
    // attribute (urdf-rs says `invalid float literal` of <robot>) and so that NaN and infinities,
    // which it accepts, never reach the model.
    for n in root.descendants().filter(|n| n.is_element()) {
        let tag = n.tag_name().name();
        for &(_, attr, count) in NUMERIC_ATTRIBUTES.iter().filter(|(e, _, _)| *e == tag) {
            let Some(v) = n.attribute(attr) else {
                continue;
            };
            let bad = |problem: String| ModelError::InvalidAttribute {
                file: file.to_string(),
                line: line(n),
                element: element_path(n),
                attribute: attr,
                value: v.chars().take(80).collect(),
                problem,
            };
            let values: Vec<&str> = v.split_whitespace().collect();
            if values.len() != count {
                return Err(bad(format!(
                    "expected {count} number(s), got {}",
                    values.len()
                )));
            }
            let bounded = !matches!(tag, "limit" | "safety_controller" | "dynamics");
            for t in values {
                match t.parse::<f64>() {
                    Ok(x) if !x.is_finite() => {
                        return Err(bad(format!("`{t}` is not finite ({x})")));
                    }
                    Ok(x) if bounded && x.abs() > MAX_MAGNITUDE => {
                        return Err(bad(format!(
                            "`{t}` is larger than {MAX_MAGNITUDE:e} in magnitude (no robot's; it would overflow the kinematics)"
                        )));
                    }
                    Ok(_) => {}
                    Err(_) => return Err(bad(format!("`{t}` is not a number"))),
                }
            }
        }
    }
    let mut links_with_inertial = BTreeSet::new();
    let mut inertial_lines = BTreeMap::new();
    let mut warnings = Vec::new();
    for n in root.children().filter(|n| n.is_element()) {
        match n.tag_name().name() {
            "joint" => {
                let name = n.attribute("name").unwrap_or("").to_string();
                let t = n.attribute("type").unwrap_or("");
                if !matches!(t, "revolute" | "continuous" | "prismatic" | "fixed") {
                    return Err(ModelError::UnknownJointType {
                        file: file.to_string(),
                        joint: name,
                        joint_type: t.to_string(),
                    });
                }
                if let Some(m) = n
                    .children()
                    .find(|c| c.is_element() && c.tag_name().name() == "mimic")
                    && t != "fixed"
                {
                    warnings.push(ModelWarning {
                        file: file.to_string(),
                        message: format!(
                            "line {}: joint `{name}` mimics `{}`: stride moves it as an independent joint (the <mimic> coupling is not modelled)",
                            line(m),
                            m.attribute("joint").unwrap_or("?")
                        ),
                    });
                }
            }
            "link" => {
                if let Some(i) = n
                    .children()
                    .find(|c| c.is_element() && c.tag_name().name() == "inertial")
                {
                    let name = n.attribute("name").unwrap_or("").to_string();
                    inertial_lines.insert(name.clone(), line(i));
                    links_with_inertial.insert(name);
                }
            }
            _ => {}
        }
    }
    Ok(Prescan {
        links_with_inertial,
        inertial_lines,
        warnings,
    })
}

/// Checks a link's inertia: non-negative mass, a positive semi-definite rotational inertia (an
/// error otherwise), principal moments that satisfy the triangle inequality (a warning otherwise:
/// physically impossible, harmless for the CoM).
fn check_inertia(
    link: &str,
    i: &InertialDesc,
    file: &str,
    line: u32,
    warnings: &mut Vec<ModelWarning>,
) -> Result<(), ModelError> {
    let bad =
        |attribute: &'static str, value: String, problem: String| ModelError::InvalidAttribute {
            file: file.to_string(),
            line,
            element: format!("link name=\"{link}\"/inertial"),
            attribute,
            value,
            problem,
        };
    if i.mass < 0.0 {
        return Err(bad(
            "mass",
            i.mass.to_string(),
            "a mass must be >= 0".into(),
        ));
    }
    let t = &i.inertia;
    let m = nalgebra::Matrix3::new(t[0], t[1], t[2], t[1], t[3], t[4], t[2], t[4], t[5]);
    let eig = m.symmetric_eigenvalues();
    let scale = eig.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let (lo, hi) = (eig.min(), eig.max());
    // Eigenvalues within rounding of zero count as zero (point masses, dummy links).
    let tol = 1e-9 * scale;
    if lo < -tol {
        return Err(bad(
            "inertia",
            format!("{t:?}"),
            format!(
                "the rotational inertia is not positive semi-definite (eigenvalues {:.3e}, {:.3e}, {:.3e})",
                eig[0], eig[1], eig[2]
            ),
        ));
    }
    let sum: f64 = eig.iter().sum();
    if hi > 0.5 * sum + tol + 1e-12 {
        warnings.push(ModelWarning {
            file: file.to_string(),
            message: format!(
                "line {line}: link `{link}`: principal moments of inertia {:.3e}, {:.3e}, {:.3e} violate the triangle inequality (not a physical body; kept as given)",
                eig[0], eig[1], eig[2]
            ),
        });
    }
    Ok(())
}

/// The collision shape of a `<geometry>`; `Err` is the reason a mesh is skipped (a warning).
fn shape_of(
    g: &urdf_rs::Geometry,
    base_dir: Option<&Path>,
    resolver: &PackageResolver,
) -> Result<GeometryShape, (String, MeshLookup)> {
    Ok(match g {
        urdf_rs::Geometry::Box { size } => GeometryShape::Box { size: size.0 },
        urdf_rs::Geometry::Cylinder { radius, length } => GeometryShape::Cylinder {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Capsule { radius, length } => GeometryShape::Capsule {
            radius: *radius,
            length: *length,
        },
        urdf_rs::Geometry::Sphere { radius } => GeometryShape::Sphere { radius: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let path = resolver
                .resolve(filename, base_dir)
                .map_err(|why| (filename.clone(), why))?;
            GeometryShape::Mesh {
                uri: filename.clone(),
                path,
                scale: scale.map(|s| s.0).unwrap_or([1.0; 3]),
            }
        }
    })
}

/// Parses URDF text into a description, with the warnings of the load: collision meshes left out
/// (missing, outside the package roots), `<mimic>` joints moved independently, non-physical
/// inertias. `file` names it in errors; `base_dir` anchors relative mesh paths. Only collision
/// meshes are resolved (visual ones are ignored).
///
/// # Errors
/// See [`RobotModel::from_urdf_str`].
pub(crate) fn description_and_warnings_from_urdf_str(
    text: &str,
    file: &str,
    base_dir: Option<&Path>,
    resolver: &PackageResolver,
) -> Result<(RobotDescription, Vec<ModelWarning>), ModelError> {
    let pre = prescan(text, file)?;
    let mut warnings = pre.warnings;
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::InvalidElement {
        file: file.to_string(),
        element: "robot".into(),
        problem: format!("the URDF parser (urdf-rs) rejects the file: {e}"),
    })?;
    let mut links = Vec::with_capacity(robot.links.len());
    let mut skipped: Vec<(String, String, MeshLookup)> = Vec::new();
    for l in &robot.links {
        let inertial = pre.links_with_inertial.contains(&l.name).then(|| {
            let i = &l.inertial;
            InertialDesc {
                xyz: i.origin.xyz.0,
                rpy: i.origin.rpy.0,
                mass: i.mass.value,
                inertia: [
                    i.inertia.ixx,
                    i.inertia.ixy,
                    i.inertia.ixz,
                    i.inertia.iyy,
                    i.inertia.iyz,
                    i.inertia.izz,
                ],
            }
        });
        if let Some(i) = &inertial {
            let line = pre.inertial_lines.get(&l.name).copied().unwrap_or(0);
            check_inertia(&l.name, i, file, line, &mut warnings)?;
        }
        let mut collisions = Vec::with_capacity(l.collision.len());
        for c in &l.collision {
            match shape_of(&c.geometry, base_dir, resolver) {
                Ok(shape) => collisions.push(CollisionDesc {
                    xyz: c.origin.xyz.0,
                    rpy: c.origin.rpy.0,
                    shape,
                }),
                Err((uri, why)) => skipped.push((l.name.clone(), uri, why)),
            }
        }
        links.push(LinkDesc {
            name: l.name.clone(),
            inertial,
            collisions,
        });
    }
    if !skipped.is_empty() {
        let (escaped, missing): (Vec<_>, Vec<_>) = skipped
            .iter()
            .partition(|(_, _, w)| matches!(w, MeshLookup::Escapes { .. }));
        for (link, _, why) in &escaped {
            warnings.push(ModelWarning {
                file: file.to_string(),
                message: format!(
                    "link `{link}`: collision mesh {why}; its collision geometry is left out"
                ),
            });
        }
        if !missing.is_empty() {
            let links: Vec<&str> = missing.iter().map(|(l, _, _)| l.as_str()).collect();
            let first = &missing[0];
            warnings.push(ModelWarning {
                file: file.to_string(),
                message: format!(
                    "{} collision mesh(es) not found, so collision checks leave out links {} (the kinematic model does not need them; `stride learn` checks self-collisions on the rest). First: `{}` {}",
                    missing.len(),
                    links.join(", "),
                    first.1,
                    first.2
                ),
            });
        }
    }
    let mut joints = Vec::with_capacity(robot.joints.len());
    for j in &robot.joints {
        let joint_type = match j.joint_type {
            urdf_rs::JointType::Revolute => DescJointType::Revolute,
            urdf_rs::JointType::Continuous => DescJointType::Continuous,
            urdf_rs::JointType::Prismatic => DescJointType::Prismatic,
            urdf_rs::JointType::Fixed => DescJointType::Fixed,
            ref other => {
                return Err(ModelError::UnknownJointType {
                    file: file.to_string(),
                    joint: j.name.clone(),
                    joint_type: format!("{other:?}").to_lowercase(),
                });
            }
        };
        joints.push(JointDesc {
            name: j.name.clone(),
            joint_type,
            parent: j.parent.link.clone(),
            child: j.child.link.clone(),
            xyz: j.origin.xyz.0,
            rpy: j.origin.rpy.0,
            axis: j.axis.xyz.0,
            lower: j.limit.lower,
            upper: j.limit.upper,
            effort: j.limit.effort,
            velocity: j.limit.velocity,
        });
    }
    Ok((
        RobotDescription {
            name: robot.name.clone(),
            links,
            joints,
        },
        warnings,
    ))
}

impl RobotModel {
    /// Loads a URDF file. `package://` URIs resolve against `resolver`'s roots, then against the
    /// URDF's ancestor folders (unless `resolver` names its own [`PackageResolver::search_from`]).
    ///
    /// # Errors
    /// [`ModelError::MissingFile`], [`ModelError::Io`], and those of [`RobotModel::from_urdf_str`].
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        resolver: &PackageResolver,
        root: RootJoint,
    ) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = read_text(path)?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        // Packages are also looked for among the URDF's ancestor folders (a package's own layout).
        let resolver = match resolver.search_from {
            Some(_) => resolver.clone(),
            None => resolver.clone().searching_from(dir),
        };
        Self::from_urdf_str(
            &text,
            &path.display().to_string(),
            Some(dir),
            &resolver,
            root,
        )
    }

    /// Loads URDF text; `file` names it in errors, `base_dir` anchors relative mesh paths.
    ///
    /// # Errors
    /// [`ModelError::Xml`] (malformed XML, nesting deeper than [`MAX_XML_DEPTH`]),
    /// [`ModelError::UnknownJointType`] (floating, planar, spherical or misspelt types),
    /// [`ModelError::InvalidAttribute`] (a number that is not finite or not a number, an inertia that
    /// is not positive semi-definite, a negative mass), [`ModelError::InvalidElement`] (rejected by
    /// the URDF parser), [`ModelError::MissingInertial`], [`ModelError::BadTree`] (several roots,
    /// links not connected to the root). Collision meshes that cannot be used are warnings
    /// ([`RobotModel::warnings`]), not errors.
    pub fn from_urdf_str(
        text: &str,
        file: &str,
        base_dir: Option<&Path>,
        resolver: &PackageResolver,
        root: RootJoint,
    ) -> Result<Self, ModelError> {
        let (desc, warnings) =
            description_and_warnings_from_urdf_str(text, file, base_dir, resolver)?;
        let mut model = Self::from_description(&desc, root, file)?;
        model.warnings = warnings;
        Ok(model)
    }
}
