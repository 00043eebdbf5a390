//! The ROS 2 command line (`--ros-args ... --`), read the way `rcl` reads it, so the node drops
//! into a launch file or a `ros2 run` line like any other: remapping (`-r from:=to`, with
//! `__node` and `__ns`), parameters (`-p name:=value`, `--params-file`) and the log level.
//! Names are resolved by ROS's rules (absolute, relative to the namespace, `~` private) before
//! a remap rule is matched, so `-r map:=/robot1/map` and `-r /map:=/robot1/map` both work.

use std::path::{Path, PathBuf};

use ros2_client::ParameterValue;

/// A ROS command line that cannot be used; each names the argument at fault.
#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    #[error("`{flag}` needs a value after it")]
    Missing { flag: String },
    #[error("`{0}` is not `from:=to`")]
    NotARule(String),
    #[error("unknown ROS argument `{0}` (this node reads -r/--remap, -p/--param, --params-file, --log-level)")]
    Unknown(String),
    #[error("`{name}` is not a valid ROS name: {reason}")]
    BadName { name: String, reason: String },
    #[error("cannot read the parameters file {path}: {reason}")]
    ParamsFile { path: PathBuf, reason: String },
    #[error("parameter `{name}`: {reason}")]
    BadValue { name: String, reason: String },
}

/// One `-r [node:]from:=to`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// Only for the node of this name, when given.
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// What follows `--ros-args`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    pub remaps: Vec<Remap>,
    /// `-p` values and parameters files, in command-line order (a later one wins).
    pub params: Vec<ParamSource>,
    pub log_level: Option<String>,
}

/// Where a parameter value came from.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSource {
    Value {
        node: Option<String>,
        name: String,
        value: ParameterValue,
    },
    File(PathBuf),
}

/// Splits a command line into the node's own arguments and the ROS arguments. `--ros-args`
/// opens a ROS section, `--` closes it, and there may be several, as with `rcl`.
pub fn split(argv: impl IntoIterator<Item = String>) -> (Vec<String>, Vec<String>) {
    let (mut own, mut ros) = (Vec::new(), Vec::new());
    let mut in_ros = false;
    for a in argv {
        match (in_ros, a.as_str()) {
            (_, "--ros-args") => in_ros = true,
            (true, "--") => in_ros = false,
            (true, _) => ros.push(a),
            (false, _) => own.push(a),
        }
    }
    (own, ros)
}

fn rule(text: &str) -> Result<(Option<String>, String, String), ArgsError> {
    let (lhs, to) = text
        .split_once(":=")
        .ok_or_else(|| ArgsError::NotARule(text.to_string()))?;
    // `node:from` targets one node; a `:` elsewhere is part of no valid name.
    let (node, from) = match lhs.split_once(':') {
        Some((node, from)) => (Some(node.to_string()), from.to_string()),
        None => (None, lhs.to_string()),
    };
    if from.is_empty() || to.is_empty() {
        return Err(ArgsError::NotARule(text.to_string()));
    }
    Ok((node, from, to.to_string()))
}

/// Reads the ROS section of a command line.
pub fn parse(ros: &[String]) -> Result<RosArgs, ArgsError> {
    let mut out = RosArgs::default();
    let mut it = ros.iter();
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| ArgsError::Missing { flag: flag.clone() })
        };
        match flag.as_str() {
            "-r" | "--remap" => {
                let (node, from, to) = rule(value()?)?;
                out.remaps.push(Remap { node, from, to });
            }
            "-p" | "--param" => {
                let (node, name, text) = rule(value()?)?;
                let value = yaml_value(&name, &text)?;
                out.params.push(ParamSource::Value { node, name, value });
            }
            "--params-file" => out.params.push(ParamSource::File(PathBuf::from(value()?))),
            "--log-level" => {
                // `--log-level name:=level` sets one logger's level; the node has one logger.
                let v = value()?;
                let level = v.rsplit_once(":=").map_or(v.as_str(), |(_, l)| l);
                out.log_level = Some(level.to_ascii_lowercase());
            }
            // Accepted for compatibility with launch files; they change nothing here.
            "--enable-rosout-logs"
            | "--disable-rosout-logs"
            | "--enable-stdout-logs"
            | "--disable-stdout-logs"
            | "--enable-external-lib-logs"
            | "--disable-external-lib-logs" => {}
            other => return Err(ArgsError::Unknown(other.to_string())),
        }
    }
    Ok(out)
}

/// A parameter's text as `rcl` reads it: as a YAML value, so `2` is an integer, `2.0` a double,
/// `true` a boolean and `[1, 2]` an integer array.
fn yaml_value(name: &str, text: &str) -> Result<ParameterValue, ArgsError> {
    let v: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| ArgsError::BadValue {
        name: name.to_string(),
        reason: e.to_string(),
    })?;
    from_yaml(name, &v)
}

fn from_yaml(name: &str, v: &serde_yaml::Value) -> Result<ParameterValue, ArgsError> {
    use serde_yaml::Value as Y;
    let bad = |reason: &str| ArgsError::BadValue {
        name: name.to_string(),
        reason: reason.to_string(),
    };
    Ok(match v {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) => match n.as_i64() {
            Some(i) => ParameterValue::Integer(i),
            None => ParameterValue::Double(n.as_f64().ok_or_else(|| bad("not a number"))?),
        },
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Sequence(items) => {
            let all = |f: fn(&Y) -> bool| items.iter().all(f);
            if all(Y::is_bool) {
                ParameterValue::BooleanArray(items.iter().filter_map(Y::as_bool).collect())
            } else if all(Y::is_i64) {
                ParameterValue::IntegerArray(items.iter().filter_map(Y::as_i64).collect())
            } else if all(Y::is_number) {
                ParameterValue::DoubleArray(items.iter().filter_map(Y::as_f64).collect())
            } else if all(Y::is_string) {
                ParameterValue::StringArray(
                    items
                        .iter()
                        .filter_map(|s| s.as_str().map(str::to_string))
                        .collect(),
                )
            } else {
                return Err(bad("an array must hold values of one type"));
            }
        }
        _ => return Err(bad("not a boolean, number, string or array of one of them")),
    })
}

/// The node's identity after `__node` and `__ns`, and the remap rules that apply to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Names {
    pub node: String,
    /// Absolute, `/` for the root.
    pub namespace: String,
    remaps: Vec<(String, String)>,
}

fn check_token(name: &str, token: &str) -> Result<(), ArgsError> {
    let bad = |reason: &str| ArgsError::BadName {
        name: name.to_string(),
        reason: reason.to_string(),
    };
    let first = token.chars().next().ok_or_else(|| bad("empty part"))?;
    if !(first.is_ascii_alphabetic() || first == '_') {
        return Err(bad("a part must start with a letter or `_`"));
    }
    if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(bad("only letters, digits and `_` are allowed"));
    }
    if token.contains("__") {
        return Err(bad("`__` is reserved"));
    }
    Ok(())
}

/// `name` resolved against `namespace` and the node: `/abs` stays, `rel` goes under the
/// namespace, `~/x` under the node's own name. Checked part by part.
pub fn resolve(name: &str, namespace: &str, node: &str) -> Result<String, ArgsError> {
    let under = |base: &str, rest: &str| {
        if base == "/" {
            format!("/{rest}")
        } else {
            format!("{base}/{rest}")
        }
    };
    let full = if name == "~" {
        under(namespace, node)
    } else if let Some(rest) = name.strip_prefix("~/") {
        under(&under(namespace, node), rest)
    } else if name.starts_with('/') {
        name.to_string()
    } else {
        under(namespace, name)
    };
    if full.len() < 2 || full.ends_with('/') {
        return Err(ArgsError::BadName {
            name: name.to_string(),
            reason: "a name must not be empty or end with `/`".into(),
        });
    }
    for token in full[1..].split('/') {
        check_token(name, token)?;
    }
    Ok(full)
}

impl Names {
    /// Applies `__node`/`__ns` (the last one given wins) and keeps the remap rules meant for
    /// this node, resolved, in order.
    pub fn new(default_node: &str, args: &RosArgs) -> Result<Names, ArgsError> {
        let mut node = default_node.to_string();
        let mut namespace = "/".to_string();
        for r in args.remaps.iter().filter(|r| r.node.is_none()) {
            match r.from.as_str() {
                "__node" | "__name" => node = r.to.clone(),
                "__ns" => namespace = r.to.clone(),
                _ => {}
            }
        }
        check_token(&node, &node)?;
        if !namespace.starts_with('/') {
            namespace.insert(0, '/');
        }
        if namespace != "/" {
            let trimmed = namespace.trim_end_matches('/').to_string();
            for token in trimmed[1..].split('/') {
                check_token(&namespace, token)?;
            }
            namespace = trimmed;
        }
        let mut remaps = Vec::new();
        for r in &args.remaps {
            if matches!(r.from.as_str(), "__node" | "__name" | "__ns") {
                continue;
            }
            if r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            remaps.push((
                resolve(&r.from, &namespace, &node)?,
                resolve(&r.to, &namespace, &node)?,
            ));
        }
        Ok(Names {
            node,
            namespace,
            remaps,
        })
    }

    /// The topic a name the node uses ends up on: resolved, then the first matching rule.
    pub fn topic(&self, name: &str) -> Result<String, ArgsError> {
        let full = resolve(name, &self.namespace, &self.node)?;
        Ok(self
            .remaps
            .iter()
            .find(|(from, _)| *from == full)
            .map_or(full, |(_, to)| to.clone()))
    }

    /// `/ns/node`, what a parameters file may key its section by.
    pub fn fully_qualified(&self) -> String {
        resolve(&self.node, &self.namespace, &self.node).unwrap_or_else(|_| self.node.clone())
    }
}

/// The parameter values meant for this node, in the order given: `-p` values and the
/// `ros__parameters` of parameters-file sections keyed by the node's name, its full name, or a
/// `/**` wildcard. Nested maps become dotted names, as in ROS.
pub fn parameters(
    args: &RosArgs,
    names: &Names,
) -> Result<Vec<(String, ParameterValue)>, ArgsError> {
    let mut out = Vec::new();
    for source in &args.params {
        match source {
            ParamSource::Value { node, name, value } => {
                if node.as_deref().is_none_or(|n| n == names.node) {
                    out.push((name.clone(), value.clone()));
                }
            }
            ParamSource::File(path) => out.extend(params_file(path, names)?),
        }
    }
    Ok(out)
}

fn params_file(path: &Path, names: &Names) -> Result<Vec<(String, ParameterValue)>, ArgsError> {
    let fail = |reason: String| ArgsError::ParamsFile {
        path: path.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).map_err(|e| fail(e.to_string()))?;
    let sections = doc
        .as_mapping()
        .ok_or_else(|| fail("the top level must map node names to sections".into()))?;
    let fq = names.fully_qualified();
    let mut out = Vec::new();
    for (key, section) in sections {
        let key = key.as_str().unwrap_or_default();
        let ours = matches!(key, "/**" | "**")
            || key == names.node
            || key == fq
            || key.strip_prefix('/') == Some(fq.trim_start_matches('/'));
        if !ours {
            continue;
        }
        let Some(params) = section.get("ros__parameters") else {
            return Err(fail(format!("section `{key}` has no `ros__parameters`")));
        };
        flatten("", params, &mut out)?;
    }
    Ok(out)
}

fn flatten(
    prefix: &str,
    v: &serde_yaml::Value,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), ArgsError> {
    match v.as_mapping() {
        Some(map) => {
            for (k, child) in map {
                let k = k.as_str().unwrap_or_default();
                let name = if prefix.is_empty() {
                    k.to_string()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&name, child, out)?;
            }
            Ok(())
        }
        None => {
            out.push((prefix.to_string(), from_yaml(prefix, v)?));
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(line: &str) -> RosArgs {
        let v: Vec<String> = line.split_whitespace().map(str::to_string).collect();
        parse(&v).unwrap()
    }

    #[test]
    fn ros_sections_are_split_from_the_nodes_own_arguments() {
        let argv = [
            "--in-process",
            "--ros-args",
            "-r",
            "a:=b",
            "--",
            "--model",
            "m",
            "--ros-args",
            "-p",
            "x:=1",
        ];
        let (own, ros) = split(argv.iter().map(|s| s.to_string()));
        assert_eq!(own, ["--in-process", "--model", "m"]);
        assert_eq!(ros, ["-r", "a:=b", "-p", "x:=1"]);
    }

    #[test]
    fn node_name_namespace_and_remaps_follow_ros_rules() {
        let a = args("-r __node:=predictor -r __ns:=/robot1 -r map:=/slam/map -r /robot1/map_predicted:=out -r other:map_uncertainty:=/nope");
        let n = Names::new("mapmae_ros2", &a).unwrap();
        assert_eq!(
            (n.node.as_str(), n.namespace.as_str()),
            ("predictor", "/robot1")
        );
        // Relative names go under the namespace; a rule matches the resolved name either way.
        assert_eq!(n.topic("map").unwrap(), "/slam/map");
        assert_eq!(n.topic("map_predicted").unwrap(), "/robot1/out");
        // A rule for another node is not ours.
        assert_eq!(
            n.topic("map_uncertainty").unwrap(),
            "/robot1/map_uncertainty"
        );
        assert_eq!(n.topic("~/debug").unwrap(), "/robot1/predictor/debug");
        assert_eq!(n.fully_qualified(), "/robot1/predictor");
        // The first matching rule wins.
        let a = args("-r map:=/first -r map:=/second");
        assert_eq!(Names::new("n", &a).unwrap().topic("map").unwrap(), "/first");
        // Defaults: the root namespace.
        let n = Names::new("mapmae_ros2", &RosArgs::default()).unwrap();
        assert_eq!(n.topic("map").unwrap(), "/map");
        assert_eq!(n.topic("/abs/x").unwrap(), "/abs/x");
    }

    #[test]
    fn bad_command_lines_are_refused_with_the_argument_named() {
        let v = |s: &str| s.split_whitespace().map(str::to_string).collect::<Vec<_>>();
        let e = parse(&v("-r map")).unwrap_err();
        assert!(e.to_string().contains("`map`"), "{e}");
        assert!(matches!(parse(&v("-r")), Err(ArgsError::Missing { .. })));
        assert!(matches!(
            parse(&v("--frobnicate")),
            Err(ArgsError::Unknown(_))
        ));
        let a = args("-r __node:=9lives");
        assert!(matches!(
            Names::new("n", &a),
            Err(ArgsError::BadName { .. })
        ));
        let a = args("-r map:=/bad//name");
        assert!(Names::new("n", &a).is_err());
        let a = args("-r map:=has-dash");
        assert!(Names::new("n", &a).is_err());
        assert!(resolve("a__b", "/", "n").is_err());
    }

    #[test]
    fn parameters_read_as_yaml_values_from_the_line_and_from_files() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(
            &file,
            "/**:\n  ros__parameters:\n    rate: 2.5\n    uncertainty:\n      samples: 4\nother_node:\n  ros__parameters:\n    rate: 9.0\n/robot1/predictor:\n  ros__parameters:\n    server_url: http://10.0.0.5:8080\n",
        )
        .unwrap();
        let a = args(&format!(
            "-r __node:=predictor -r __ns:=/robot1 -p use_sim_time:=true -p free_thresh:=0.2 -p other_node:rate:=7.0 --params-file {} -p names:=[a,b] -p n:=3",
            file.display()
        ));
        let n = Names::new("x", &a).unwrap();
        let p = parameters(&a, &n).unwrap();
        let get = |k: &str| p.iter().rev().find(|(n, _)| n == k).map(|(_, v)| v.clone());
        assert_eq!(get("use_sim_time"), Some(ParameterValue::Boolean(true)));
        assert_eq!(get("free_thresh"), Some(ParameterValue::Double(0.2)));
        assert_eq!(get("rate"), Some(ParameterValue::Double(2.5)));
        assert_eq!(get("uncertainty.samples"), Some(ParameterValue::Integer(4)));
        assert_eq!(
            get("server_url"),
            Some(ParameterValue::String("http://10.0.0.5:8080".into()))
        );
        assert_eq!(
            get("names"),
            Some(ParameterValue::StringArray(vec!["a".into(), "b".into()]))
        );
        assert_eq!(get("n"), Some(ParameterValue::Integer(3)));
        let missing = args("--params-file /nonexistent/p.yaml");
        let e = parameters(&missing, &n).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/p.yaml"), "{e}");
    }
}
