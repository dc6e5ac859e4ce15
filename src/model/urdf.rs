//! URDF loading: a root link (the satellite, which the engine makes a floating base), a serial
//! chain of revolute joints, then exactly one prismatic joint whose child link carries a
//! collision sphere, the end effector. Fixed joints, branches and other joint types are refused
//! with a message naming the file and element.

use super::{Body, Joint, JointKind, RobotModel, MAX_REVOLUTE, MIN_REVOLUTE};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::path::Path;

/// A URDF that cannot be used, with the file and (where known) the line.
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct UrdfError {
    pub file: String,
    pub line: Option<u32>,
    pub message: String,
}

/// Load a robot model from a URDF file.
pub fn load(path: &Path) -> Result<RobotModel, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|e| UrdfError {
        file: path.display().to_string(),
        line: None,
        message: format!("cannot read the robot model: {e}"),
    })?;
    parse(&text, &path.display().to_string())
}

/// A link as read: name, mass properties, its collision sphere (centre, radius), line.
type ParsedLink = (String, Body, Option<(Vector3<f64>, f64)>, u32);

struct RawJoint {
    name: String,
    kind: JointKind,
    parent: String,
    child: String,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
    line: u32,
}

/// Parse URDF text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<RobotModel, UrdfError> {
    let err = |line: Option<u32>, message: String| UrdfError {
        file: file.to_string(),
        line,
        message,
    };
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| err(Some(e.pos().row), format!("malformed XML: {e}")))?;
    let line_of = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(err(Some(1), "the root element must be <robot>".into()));
    }
    let name = robot.attribute("name").unwrap_or("robot").to_string();

    let mut links: Vec<ParsedLink> = Vec::new();
    let mut joints: Vec<RawJoint> = Vec::new();
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => {
                let link_name = node
                    .attribute("name")
                    .ok_or_else(|| err(Some(line_of(node)), "<link> without a name".into()))?
                    .to_string();
                let body = parse_inertial(node, &link_name, file, &line_of)?;
                let sphere = parse_collision_sphere(node, file, &line_of)?;
                links.push((link_name, body, sphere, line_of(node)));
            }
            "joint" => joints.push(parse_joint(node, file, &line_of)?),
            _ => {}
        }
    }

    // The root: the one link that is no joint's child.
    let roots: Vec<&str> = links
        .iter()
        .map(|l| l.0.as_str())
        .filter(|l| !joints.iter().any(|j| j.child == *l))
        .collect();
    if roots.len() != 1 {
        return Err(err(
            None,
            format!("expected exactly one root link (the satellite), found {roots:?}"),
        ));
    }
    let find_link = |n: &str| links.iter().find(|l| l.0 == n);
    let (base_name, base_body, _, _) = find_link(roots[0]).unwrap().clone();
    let _ = base_name;

    // Walk the chain from the root.
    let mut chain_joints = Vec::new();
    let mut chain_bodies = Vec::new();
    let mut current = roots[0].to_string();
    let mut ee_sphere = None;
    loop {
        let children: Vec<&RawJoint> = joints.iter().filter(|j| j.parent == current).collect();
        if children.is_empty() {
            break;
        }
        if children.len() > 1 {
            return Err(err(
                Some(children[1].line),
                format!("link '{current}' has more than one child joint: only serial chains are supported"),
            ));
        }
        let j = children[0];
        let (_, body, sphere, _) = find_link(&j.child).ok_or_else(|| {
            err(
                Some(j.line),
                format!(
                    "joint '{}' names an unknown child link '{}'",
                    j.name, j.child
                ),
            )
        })?;
        chain_joints.push(j);
        chain_bodies.push(body.clone());
        ee_sphere = *sphere;
        current = j.child.clone();
    }
    if chain_joints.len() != joints.len() {
        return Err(err(
            None,
            "some joints are not on the chain from the root link".into(),
        ));
    }
    let n = chain_joints.len();
    if n == 0 || chain_joints[n - 1].kind != JointKind::Prismatic {
        return Err(err(
            None,
            "the last joint of the chain must be the prismatic compliant stage".into(),
        ));
    }
    let n_revolute = n - 1;
    if let Some(j) = chain_joints[..n_revolute]
        .iter()
        .find(|j| j.kind != JointKind::Revolute)
    {
        return Err(err(
            Some(j.line),
            format!(
                "joint '{}': every joint before the last must be revolute",
                j.name
            ),
        ));
    }
    if !(MIN_REVOLUTE..=MAX_REVOLUTE).contains(&n_revolute) {
        return Err(err(
            None,
            format!(
                "the chain has {n_revolute} revolute joints; expected {MIN_REVOLUTE} to {MAX_REVOLUTE}"
            ),
        ));
    }
    let slider = chain_joints[n - 1];
    let limits = slider.limits.ok_or_else(|| {
        err(
            Some(slider.line),
            format!(
                "prismatic joint '{}' needs <limit lower upper>",
                slider.name
            ),
        )
    })?;
    if limits.0 >= limits.1 {
        return Err(err(
            Some(slider.line),
            format!(
                "prismatic joint '{}': limit lower must be below upper",
                slider.name
            ),
        ));
    }
    let (ee_offset, ee_radius) = ee_sphere.ok_or_else(|| {
        err(
            None,
            format!(
                "the end-effector link '{}' needs a <collision> with a <sphere radius>",
                slider.child
            ),
        )
    })?;

    Ok(RobotModel {
        name,
        base: base_body,
        joints: chain_joints
            .iter()
            .map(|j| Joint {
                name: j.name.clone(),
                kind: j.kind,
                axis: j.axis,
                placement_rotation: j.rotation,
                placement_translation: j.translation,
            })
            .collect(),
        bodies: chain_bodies,
        n_revolute,
        ee_offset,
        ee_radius,
        slider_limits: limits,
    })
}

fn parse_vec3(s: &str) -> Option<Vector3<f64>> {
    let v: Vec<f64> = s
        .split_whitespace()
        .map(|t| t.parse().ok())
        .collect::<Option<_>>()?;
    (v.len() == 3 && v.iter().all(|x| x.is_finite())).then(|| Vector3::new(v[0], v[1], v[2]))
}

fn parse_origin(
    node: roxmltree::Node,
    file: &str,
    line: u32,
) -> Result<(Matrix3<f64>, Vector3<f64>), UrdfError> {
    let Some(o) = node.children().find(|c| c.has_tag_name("origin")) else {
        return Ok((Matrix3::identity(), Vector3::zeros()));
    };
    let bad = |key: &str| UrdfError {
        file: file.into(),
        line: Some(line),
        message: format!("<origin {key}> must hold three finite numbers"),
    };
    let xyz = match o.attribute("xyz") {
        Some(s) => parse_vec3(s).ok_or_else(|| bad("xyz"))?,
        None => Vector3::zeros(),
    };
    let rpy = match o.attribute("rpy") {
        Some(s) => parse_vec3(s).ok_or_else(|| bad("rpy"))?,
        None => Vector3::zeros(),
    };
    let rotation = Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z).into_inner();
    Ok((rotation, xyz))
}

fn parse_number(
    node: roxmltree::Node,
    attr: &str,
    file: &str,
    line: u32,
) -> Result<f64, UrdfError> {
    node.attribute(attr)
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|x| x.is_finite())
        .ok_or_else(|| UrdfError {
            file: file.into(),
            line: Some(line),
            message: format!(
                "<{} {attr}> must be a finite number",
                node.tag_name().name()
            ),
        })
}

fn parse_inertial(
    link: roxmltree::Node,
    name: &str,
    file: &str,
    line_of: &dyn Fn(roxmltree::Node) -> u32,
) -> Result<Body, UrdfError> {
    let Some(inertial) = link.children().find(|c| c.has_tag_name("inertial")) else {
        return Err(UrdfError {
            file: file.into(),
            line: Some(line_of(link)),
            message: format!("link '{name}' has no <inertial>: every moving body needs mass"),
        });
    };
    let line = line_of(inertial);
    let (rotation, com) = parse_origin(inertial, file, line)?;
    let mass_node = inertial.children().find(|c| c.has_tag_name("mass"));
    let inertia_node = inertial.children().find(|c| c.has_tag_name("inertia"));
    let (Some(mass_node), Some(inertia_node)) = (mass_node, inertia_node) else {
        return Err(UrdfError {
            file: file.into(),
            line: Some(line),
            message: format!("link '{name}': <inertial> needs <mass> and <inertia>"),
        });
    };
    let mass = parse_number(mass_node, "value", file, line_of(mass_node))?;
    if mass <= 0.0 {
        return Err(UrdfError {
            file: file.into(),
            line: Some(line_of(mass_node)),
            message: format!("link '{name}': mass must be positive, got {mass}"),
        });
    }
    let il = line_of(inertia_node);
    let g = |a: &str| parse_number(inertia_node, a, file, il);
    let (ixx, ixy, ixz, iyy, iyz, izz) = (
        g("ixx")?,
        g("ixy")?,
        g("ixz")?,
        g("iyy")?,
        g("iyz")?,
        g("izz")?,
    );
    let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    if let Err([a, b, c]) = super::inertia_physical(&local) {
        return Err(UrdfError {
            file: file.into(),
            line: Some(il),
            message: format!(
                "link '{name}': inertia must be positive definite and satisfy the triangle inequality (principal moments {a}, {b}, {c})"
            ),
        });
    }
    Ok(Body {
        name: name.to_string(),
        mass,
        com,
        inertia_com: rotation * local * rotation.transpose(),
    })
}

fn parse_collision_sphere(
    link: roxmltree::Node,
    file: &str,
    line_of: &dyn Fn(roxmltree::Node) -> u32,
) -> Result<Option<(Vector3<f64>, f64)>, UrdfError> {
    for col in link.children().filter(|c| c.has_tag_name("collision")) {
        let line = line_of(col);
        let (_, xyz) = parse_origin(col, file, line)?;
        if let Some(sphere) = col.descendants().find(|c| c.has_tag_name("sphere")) {
            let r = parse_number(sphere, "radius", file, line_of(sphere))?;
            if r <= 0.0 {
                return Err(UrdfError {
                    file: file.into(),
                    line: Some(line_of(sphere)),
                    message: format!("sphere radius must be positive, got {r}"),
                });
            }
            return Ok(Some((xyz, r)));
        }
    }
    Ok(None)
}

fn parse_joint(
    node: roxmltree::Node,
    file: &str,
    line_of: &dyn Fn(roxmltree::Node) -> u32,
) -> Result<RawJoint, UrdfError> {
    let line = line_of(node);
    let err = |message: String| UrdfError {
        file: file.into(),
        line: Some(line),
        message,
    };
    let name = node.attribute("name").unwrap_or("?").to_string();
    let kind = match node.attribute("type") {
        Some("revolute") => JointKind::Revolute,
        Some("prismatic") => JointKind::Prismatic,
        other => {
            return Err(err(format!(
                "joint '{name}': type {other:?} is not supported (expected revolute or prismatic)"
            )))
        }
    };
    let link_attr = |tag: &str| {
        node.children()
            .find(|c| c.has_tag_name(tag))
            .and_then(|c| c.attribute("link"))
            .map(str::to_string)
            .ok_or_else(|| err(format!("joint '{name}' needs <{tag} link=...>")))
    };
    let parent = link_attr("parent")?;
    let child = link_attr("child")?;
    let (rotation, translation) = parse_origin(node, file, line)?;
    let axis = match node.children().find(|c| c.has_tag_name("axis")) {
        Some(a) => a.attribute("xyz").and_then(parse_vec3).ok_or_else(|| {
            err(format!(
                "joint '{name}': <axis xyz> must hold three numbers"
            ))
        })?,
        None => Vector3::x(),
    };
    if axis.norm() < 1e-12 {
        return Err(err(format!("joint '{name}': axis must not be zero")));
    }
    let limits = node
        .children()
        .find(|c| c.has_tag_name("limit"))
        .and_then(|l| {
            Some((
                l.attribute("lower")?.parse().ok()?,
                l.attribute("upper")?.parse().ok()?,
            ))
        });
    Ok(RawJoint {
        name,
        kind,
        parent,
        child,
        rotation,
        translation,
        axis: axis.normalize(),
        limits,
        line,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_arm_loads_with_the_spec_values() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/paper_arm.urdf");
        let m = load(&path).unwrap();
        assert_eq!(m.n_revolute, 7);
        assert_eq!(m.joints.len(), 8);
        assert!((m.total_mass() - 119.19).abs() < 1e-12);
        assert!((m.ee_radius - 0.05).abs() < 1e-15);
        assert_eq!(m.slider_limits, (-0.03, 0.03));
        assert!((m.joints[0].placement_translation - Vector3::new(0.2, 0.1, 0.4)).norm() < 1e-15);
        assert!((m.bodies[1].inertia_com[(1, 1)] - 1.25).abs() < 1e-15);
    }

    #[test]
    fn branch_is_refused_with_the_file_name() {
        let text = r#"<robot name="r"><link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
        <link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
        <link name="c"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
        <joint name="j1" type="revolute"><parent link="a"/><child link="b"/></joint>
        <joint name="j2" type="revolute"><parent link="a"/><child link="c"/></joint></robot>"#;
        let e = parse(text, "x.urdf").unwrap_err();
        assert!(e.to_string().starts_with("x.urdf:"), "{e}");
        assert!(e.message.contains("more than one child"), "{e}");
    }
}
