//! URDF loading (through `urdf-rs`) with `package://` URIs resolved against user-given roots.
//!
//! The text is first read with `roxmltree` to report malformed XML with a position and to catch what
//! `urdf-rs` would silently accept or reject without naming the element: unknown joint types and links
//! without `<inertial>` (which `urdf-rs` replaces by zero mass).
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::description::{
    CollisionDesc, DescJointType, GeometryShape, InertialDesc, JointDesc, LinkDesc,
    RobotDescription,
};
use super::{ModelError, RobotModel, RootJoint};

/// Resolves `package://NAME/rest` URIs: for each root `R`, tries `R/NAME/rest`, then `R/rest` when `R`
/// itself is named `NAME`. `file://` URIs are absolute; other relative paths are taken relative to the
/// URDF file's folder.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PackageResolver {
    /// Package roots, tried in order.
    pub roots: Vec<PathBuf>,
}

impl PackageResolver {
    /// A resolver with these roots.
    pub fn new<P: Into<PathBuf>>(roots: impl IntoIterator<Item = P>) -> Self {
        Self {
            roots: roots.into_iter().map(Into::into).collect(),
        }
    }

    /// The candidate paths for a URI, in the order tried.
    pub fn candidates(&self, uri: &str, base_dir: Option<&Path>) -> Vec<PathBuf> {
        if let Some(rest) = uri.strip_prefix("package://") {
            let (pkg, tail) = rest.split_once('/').unwrap_or((rest, ""));
            let mut out = Vec::new();
            for r in &self.roots {
                out.push(r.join(pkg).join(tail));
                if r.file_name().is_some_and(|n| n == pkg) {
                    out.push(r.join(tail));
                }
            }
            out
        } else if let Some(abs) = uri.strip_prefix("file://") {
            vec![PathBuf::from(abs)]
        } else {
            let p = PathBuf::from(uri);
            match base_dir {
                Some(b) if p.is_relative() => vec![b.join(p)],
                _ => vec![p],
            }
        }
    }

    /// The first existing candidate.
    pub fn resolve(&self, uri: &str, base_dir: Option<&Path>) -> Result<PathBuf, Vec<PathBuf>> {
        let c = self.candidates(uri, base_dir);
        c.iter().find(|p| p.is_file()).cloned().ok_or(c)
    }
}

pub(crate) fn read_text(path: &Path) -> Result<String, ModelError> {
    if !path.exists() {
        return Err(ModelError::MissingFile {
            file: path.to_path_buf(),
        });
    }
    std::fs::read_to_string(path).map_err(|e| ModelError::Io {
        file: path.to_path_buf(),
        message: e.to_string(),
    })
}

pub(crate) fn parse_xml<'a>(
    text: &'a str,
    file: &str,
) -> Result<roxmltree::Document<'a>, ModelError> {
    roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        ModelError::Xml {
            file: file.to_string(),
            line: p.row,
            column: p.col,
            message: e.to_string(),
        }
    })
}

/// What the pre-scan learns that urdf-rs hides.
struct Prescan {
    links_with_inertial: BTreeSet<String>,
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
    let mut links_with_inertial = BTreeSet::new();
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
            }
            "link"
                if n.children()
                    .any(|c| c.is_element() && c.tag_name().name() == "inertial") =>
            {
                links_with_inertial.insert(n.attribute("name").unwrap_or("").to_string());
            }
            _ => {}
        }
    }
    Ok(Prescan {
        links_with_inertial,
    })
}

fn shape_of(
    g: &urdf_rs::Geometry,
    link: &str,
    file: &str,
    base_dir: Option<&Path>,
    resolver: &PackageResolver,
) -> Result<GeometryShape, ModelError> {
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
            let path =
                resolver
                    .resolve(filename, base_dir)
                    .map_err(|tried| ModelError::MissingMesh {
                        file: file.to_string(),
                        link: link.to_string(),
                        uri: filename.clone(),
                        tried,
                    })?;
            GeometryShape::Mesh {
                uri: filename.clone(),
                path,
                scale: scale.map(|s| s.0).unwrap_or([1.0; 3]),
            }
        }
    })
}

/// Parses URDF text into a description. `file` names it in errors; `base_dir` anchors relative mesh
/// paths. Only collision meshes are resolved (visual ones are ignored).
///
/// # Errors
/// See [`RobotModel::from_urdf_str`].
pub fn description_from_urdf_str(
    text: &str,
    file: &str,
    base_dir: Option<&Path>,
    resolver: &PackageResolver,
) -> Result<RobotDescription, ModelError> {
    let pre = prescan(text, file)?;
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::InvalidElement {
        file: file.to_string(),
        element: "robot".into(),
        problem: e.to_string(),
    })?;
    let mut links = Vec::with_capacity(robot.links.len());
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
        if let Some(i) = &inertial
            && !(i.mass >= 0.0 && i.mass.is_finite())
        {
            return Err(ModelError::InvalidElement {
                file: file.to_string(),
                element: format!("link name=\"{}\"/inertial/mass", l.name),
                problem: format!("mass {} is not a finite non-negative number", i.mass),
            });
        }
        let mut collisions = Vec::with_capacity(l.collision.len());
        for c in &l.collision {
            collisions.push(CollisionDesc {
                xyz: c.origin.xyz.0,
                rpy: c.origin.rpy.0,
                shape: shape_of(&c.geometry, &l.name, file, base_dir, resolver)?,
            });
        }
        links.push(LinkDesc {
            name: l.name.clone(),
            inertial,
            collisions,
        });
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
    Ok(RobotDescription {
        name: robot.name.clone(),
        links,
        joints,
    })
}

impl RobotModel {
    /// Loads a URDF file.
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
        Self::from_urdf_str(
            &text,
            &path.display().to_string(),
            path.parent(),
            resolver,
            root,
        )
    }

    /// Loads URDF text; `file` names it in errors, `base_dir` anchors relative mesh paths.
    ///
    /// # Errors
    /// [`ModelError::Xml`] (malformed XML), [`ModelError::UnknownJointType`] (floating, planar,
    /// spherical or misspelt types), [`ModelError::InvalidElement`] (rejected by the URDF parser),
    /// [`ModelError::MissingMesh`], [`ModelError::MissingInertial`], [`ModelError::BadTree`].
    pub fn from_urdf_str(
        text: &str,
        file: &str,
        base_dir: Option<&Path>,
        resolver: &PackageResolver,
        root: RootJoint,
    ) -> Result<Self, ModelError> {
        let desc = description_from_urdf_str(text, file, base_dir, resolver)?;
        Self::from_description(&desc, root, file)
    }
}
