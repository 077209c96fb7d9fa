//! The parts of SRDF that matter here: `group_state` (named reference configurations) and
//! `disable_collisions` (link pairs never checked), read with `roxmltree`.
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::urdf::{parse_xml, read_text};
use super::{JointKind, ModelError, ModelWarning, RobotModel};

/// A parsed SRDF.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Srdf {
    /// Source name used in errors.
    pub file: String,
    /// `group_state name -> [(joint, values)]`, in file order.
    pub group_states: Vec<(String, Vec<(String, String)>)>,
    /// `disable_collisions` link pairs.
    pub disabled_collisions: Vec<(String, String)>,
}

impl Srdf {
    /// Reads an SRDF file.
    ///
    /// # Errors
    /// [`ModelError::MissingFile`], [`ModelError::Io`], [`ModelError::Xml`].
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = read_text(path)?;
        Self::from_str(&text, &path.display().to_string())
    }

    /// Parses SRDF text; `file` names it in errors.
    ///
    /// # Errors
    /// [`ModelError::Xml`] for malformed XML, [`ModelError::InvalidElement`] for missing attributes.
    #[allow(clippy::should_implement_trait)]
    pub fn from_str(text: &str, file: &str) -> Result<Self, ModelError> {
        let doc = parse_xml(text, file)?;
        let missing = |element: &str, attr: &str| ModelError::InvalidElement {
            file: file.to_string(),
            element: element.to_string(),
            problem: format!("missing attribute `{attr}`"),
        };
        let mut out = Srdf {
            file: file.to_string(),
            ..Default::default()
        };
        for n in doc.root_element().children().filter(|n| n.is_element()) {
            match n.tag_name().name() {
                "group_state" => {
                    let name = n
                        .attribute("name")
                        .ok_or_else(|| missing("group_state", "name"))?;
                    let mut joints = Vec::new();
                    for j in n
                        .children()
                        .filter(|c| c.is_element() && c.tag_name().name() == "joint")
                    {
                        let jn = j
                            .attribute("name")
                            .ok_or_else(|| missing("group_state/joint", "name"))?;
                        let v = j
                            .attribute("value")
                            .ok_or_else(|| missing("group_state/joint", "value"))?;
                        joints.push((jn.to_string(), v.to_string()));
                    }
                    out.group_states.push((name.to_string(), joints));
                }
                "disable_collisions" => {
                    let a = n
                        .attribute("link1")
                        .ok_or_else(|| missing("disable_collisions", "link1"))?;
                    let b = n
                        .attribute("link2")
                        .ok_or_else(|| missing("disable_collisions", "link2"))?;
                    out.disabled_collisions.push((a.to_string(), b.to_string()));
                }
                _ => {}
            }
        }
        Ok(out)
    }
}

impl RobotModel {
    /// Stores the SRDF's reference configurations (each starts from [`RobotModel::neutral`], the
    /// joints it names are set) and its disabled collision pairs.
    ///
    /// Entries for joints this model lacks are skipped with one [`ModelWarning`] listing them all (as
    /// Pinocchio does), and disabled pairs naming unknown links are kept (they match nothing): one SRDF
    /// often serves several URDF variants of a robot.
    ///
    /// # Errors
    /// [`ModelError::BadJointValue`] when a value does not parse, is not finite or larger than
    /// [`MAX_MAGNITUDE`](super::MAX_MAGNITUDE) in magnitude, or has the wrong count.
    pub fn apply_srdf(&mut self, srdf: &Srdf) -> Result<(), ModelError> {
        let mut configs = Vec::new();
        let mut unknown: Vec<String> = Vec::new();
        for (name, joints) in &srdf.group_states {
            let mut q = self.neutral();
            for (jn, value) in joints {
                let Some(j) = self.joint_id(jn).map(|i| &self.joints[i]) else {
                    let entry = format!("{name}/{jn}");
                    if !unknown.contains(&entry) {
                        unknown.push(entry);
                    }
                    continue;
                };
                let nq = j.kind.nq();
                let bad = || ModelError::BadJointValue {
                    file: srdf.file.clone(),
                    config: name.clone(),
                    joint: jn.clone(),
                    expected: nq,
                    value: value.clone(),
                };
                let vals: Vec<f64> = value
                    .split_whitespace()
                    .map(|t| t.parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| bad())?;
                // Bounded as the URDF's numbers are: a posture 1e308 m away overflows the CoM.
                if vals.len() != nq
                    || vals
                        .iter()
                        .any(|x| !(x.is_finite() && x.abs() <= super::urdf::MAX_MAGNITUDE))
                {
                    return Err(bad());
                }
                q[j.idx_q..j.idx_q + nq].copy_from_slice(&vals);
                if j.kind == JointKind::FreeFlyer {
                    let s = &mut q[j.idx_q + 3..j.idx_q + 7];
                    let n = s.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if n.is_nan() || n <= 0.0 {
                        return Err(bad());
                    }
                    s.iter_mut().for_each(|x| *x /= n);
                }
            }
            configs.push((name.clone(), q));
        }
        self.reference_configurations.extend(configs);
        if !unknown.is_empty() {
            self.warnings.push(ModelWarning {
                file: srdf.file.clone(),
                message: format!(
                    "{} group_state joint(s) not in the URDF, skipped (group_state/joint): {}",
                    unknown.len(),
                    unknown.join(", ")
                ),
            });
        }
        self.disabled_collisions
            .extend(srdf.disabled_collisions.iter().cloned());
        Ok(())
    }
}
