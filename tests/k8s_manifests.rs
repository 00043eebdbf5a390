//! The scale-out manifests under `docker/`, checked offline. `kubernetes-validate` (pinned, in a
//! venv outside the repository) checks every Kubernetes manifest against a pinned API version's
//! schemas in strict mode; the tests here then check what a schema cannot: that the probes hit
//! the server's real endpoints, the flags are real `MAPMAE_*` variables with valid values, the
//! grace period covers the server's drain, and the autoscaler, budget and Service select the
//! Deployment's pods. The compose file gets the same checks where they apply.

mod common;

use clap::{ArgAction, CommandFactory, FromArgMatches};
use mapmae::server::ServerConfig;
use serde::Deserialize;
use serde_yaml::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The validator release the checks were written against.
const PIN: &str = "1.35.0";
/// The Kubernetes API version the manifests must be valid for.
const KUBERNETES: &str = "1.35.0";

fn docker_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docker")
}

fn manifest_paths() -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(docker_dir().join("k8s"))
        .expect("docker/k8s exists")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml" || e == "yml"))
        .collect();
    paths.sort();
    paths
}

fn load(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).expect("readable manifest");
    serde_yaml::Deserializer::from_str(&text)
        .map(|doc| Value::deserialize(doc).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .filter(|v| !v.is_null())
        .collect()
}

/// Every Kubernetes object under `docker/k8s/`, by kind; exactly one of each is expected.
fn objects() -> BTreeMap<String, Value> {
    let mut by_kind = BTreeMap::new();
    for path in manifest_paths() {
        for doc in load(&path) {
            let kind = doc["kind"]
                .as_str()
                .expect("every object has a kind")
                .to_string();
            assert!(
                by_kind.insert(kind.clone(), doc).is_none(),
                "two {kind} objects"
            );
        }
    }
    by_kind
}

fn object(kind: &str) -> Value {
    objects()
        .remove(kind)
        .unwrap_or_else(|| panic!("docker/k8s has no {kind}"))
}

fn str_at<'a>(v: &'a Value, what: &str) -> &'a str {
    v.as_str()
        .unwrap_or_else(|| panic!("{what} is not a string: {v:?}"))
}

fn int_at(v: &Value, what: &str) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("{what} is not a whole number: {v:?}"))
}

fn validator() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        common::venv::Tool {
            package: "kubernetes-validate",
            version: PIN,
            executable: "kubernetes-validate",
            venv_override: "MAPMAE_KUBERNETES_VALIDATE_VENV",
        }
        .install()
    })
    .clone()
}

fn validate(files: &[PathBuf]) -> Command {
    let mut cmd = Command::new(validator());
    cmd.args(["--kubernetes-version", KUBERNETES, "--strict", "--no-warn"])
        .args(files);
    cmd
}

#[test]
fn every_manifest_validates_strictly_against_the_pinned_kubernetes() {
    let files = manifest_paths();
    let kinds: Vec<String> = objects().into_keys().collect();
    assert_eq!(
        kinds,
        [
            "ConfigMap",
            "Deployment",
            "HorizontalPodAutoscaler",
            "PodDisruptionBudget",
            "Service"
        ]
    );
    let text = common::venv::run(&mut validate(&files), "kubernetes-validate");
    for file in &files {
        let name = file.file_name().unwrap().to_string_lossy();
        assert!(
            text.lines()
                .any(|l| l.contains(name.as_ref()) && l.contains("passed")),
            "{name} was not reported as passed:\n{text}"
        );
    }
}

/// The validator would be no check at all if it let an unknown field through.
#[test]
fn the_validator_refuses_a_misspelt_field() {
    let dir = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(docker_dir().join("k8s/service.yaml")).expect("service");
    assert!(text.contains("  selector:"), "service.yaml changed shape");
    let bad = dir.path().join("service.yaml");
    std::fs::write(&bad, text.replacen("  selector:", "  selectr:", 1)).expect("write");
    let out = validate(&[bad]).output().expect("kubernetes-validate runs");
    assert!(
        !out.status.success(),
        "a Service with `selectr` passed:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

/// The clap arguments of the server, by the environment variable each reads.
fn args_by_env() -> BTreeMap<String, clap::Arg> {
    ServerConfig::command()
        .get_arguments()
        .filter_map(|a| Some((a.get_env()?.to_string_lossy().to_string(), a.clone())))
        .collect()
}

/// The settings a set of `MAPMAE_*` variables gives the server, parsed as the server parses
/// its flags (so a value it would refuse fails here), without touching this process's
/// environment, which other tests read.
fn config_from(vars: &BTreeMap<String, String>) -> ServerConfig {
    let args = args_by_env();
    let mut argv = vec!["mapmae-server".to_string()];
    for (name, value) in vars {
        let arg = args
            .get(name)
            .unwrap_or_else(|| panic!("{name} is not an environment variable of the server"));
        let flag = format!("--{}", arg.get_long().expect("every flag is long"));
        match arg.get_action() {
            ArgAction::SetTrue => {
                assert!(
                    matches!(value.as_str(), "true" | "false"),
                    "{name}={value}: not a boolean"
                );
                if value == "true" {
                    argv.push(flag);
                }
            }
            _ => {
                argv.push(flag);
                argv.push(value.clone());
            }
        }
    }
    let matches = ServerConfig::command()
        .try_get_matches_from(&argv)
        .unwrap_or_else(|e| panic!("the server refuses {argv:?}: {e}"));
    ServerConfig::from_arg_matches(&matches).expect("settings")
}

fn configmap_vars() -> BTreeMap<String, String> {
    let cm = object("ConfigMap");
    cm["data"]
        .as_mapping()
        .expect("ConfigMap data")
        .iter()
        .map(|(k, v)| {
            let k = str_at(k, "ConfigMap key").to_string();
            let v = str_at(v, &k).to_string();
            (k, v)
        })
        .collect()
}

/// The longest, in seconds, an admitted request can still take after SIGTERM: the server
/// stops accepting and then answers every request it has, each bounded by the time its client
/// may take to send headers and body plus the request's own deadline.
fn drain_seconds(config: &ServerConfig) -> u64 {
    let ms =
        config.header_read_timeout_ms + config.body_read_timeout_ms + config.request_timeout_ms;
    ms.div_ceil(1000)
}

#[test]
fn the_configmap_sets_only_real_flags_to_values_the_server_accepts() {
    let vars = configmap_vars();
    assert!(!vars.is_empty());
    assert!(
        !vars.contains_key("MAPMAE_API_KEY"),
        "the API key belongs in a Secret, not a ConfigMap"
    );
    let config = config_from(&vars);
    assert_eq!(
        config.host, "0.0.0.0",
        "in a pod the server must listen beyond loopback"
    );
    assert_eq!(
        config.model.as_deref(),
        Some("/opt/mapmae/weights/mapmae-small"),
        "docker/Dockerfile puts the default model there"
    );
    let dockerfile = std::fs::read_to_string(docker_dir().join("Dockerfile")).expect("Dockerfile");
    assert!(dockerfile.contains("/opt/mapmae/weights"));
}

fn pod_spec(deploy: &Value) -> &Value {
    &deploy["spec"]["template"]["spec"]
}

fn server_container(deploy: &Value) -> &Value {
    let containers = pod_spec(deploy)["containers"]
        .as_sequence()
        .expect("containers");
    assert_eq!(containers.len(), 1, "one container, the server");
    &containers[0]
}

#[tokio::test]
async fn probes_hit_the_servers_readiness_and_liveness_endpoints() {
    let deploy = object("Deployment");
    let c = server_container(&deploy);
    let port = configmap_vars()["MAPMAE_PORT"]
        .parse::<u64>()
        .expect("port");
    let ports = c["ports"].as_sequence().expect("ports");
    let http = ports
        .iter()
        .find(|p| p["name"] == "http")
        .expect("a port named http");
    assert_eq!(int_at(&http["containerPort"], "containerPort"), port);
    let probe_path = |probe: &str| {
        let get = &c[probe]["httpGet"];
        assert_eq!(get["port"], "http", "{probe} port");
        str_at(&get["path"], probe).to_string()
    };
    assert_eq!(probe_path("readinessProbe"), "/health");
    assert_eq!(probe_path("livenessProbe"), "/live");
    assert_eq!(probe_path("startupProbe"), "/live");
    // And those paths answer 200 on a ready server.
    let app = common::app().await;
    for path in ["/health", "/live"] {
        let (status, _, body) = common::send(&app, common::get(path)).await;
        assert_eq!(status, 200, "{path}: {}", String::from_utf8_lossy(&body));
    }
}

#[test]
fn the_pod_runs_as_non_root_on_a_read_only_root_with_no_privilege() {
    let deploy = object("Deployment");
    let pod = pod_spec(&deploy);
    assert_eq!(pod["securityContext"]["runAsNonRoot"], true);
    assert!(int_at(&pod["securityContext"]["runAsUser"], "runAsUser") > 0);
    let sc = &server_container(&deploy)["securityContext"];
    assert_eq!(sc["readOnlyRootFilesystem"], true);
    assert_eq!(sc["allowPrivilegeEscalation"], false);
    let drop = sc["capabilities"]["drop"].as_sequence().expect("drop list");
    assert!(
        drop.iter().any(|c| c == "ALL"),
        "capabilities not all dropped"
    );
    assert!(sc["capabilities"]["add"].is_null(), "capabilities added");
    // Whatever is mounted writable is an emptyDir, never the image or the host.
    let volumes = pod["volumes"].as_sequence().cloned().unwrap_or_default();
    for mount in server_container(&deploy)["volumeMounts"]
        .as_sequence()
        .cloned()
        .unwrap_or_default()
    {
        let name = &mount["name"];
        let vol = volumes
            .iter()
            .find(|v| &v["name"] == name)
            .unwrap_or_else(|| panic!("mount {name:?} has no volume"));
        assert!(
            vol["emptyDir"].is_mapping(),
            "volume {name:?} is not an emptyDir"
        );
    }
}

/// Kubernetes quantities as the manifests write them: cores or millicores, Mi or Gi.
fn quantity(v: &Value) -> f64 {
    let s = match v {
        Value::Number(n) => return n.as_f64().expect("number"),
        other => str_at(other, "quantity"),
    };
    let (digits, scale) = if let Some(d) = s.strip_suffix("Mi") {
        (d, 1024.0 * 1024.0)
    } else if let Some(d) = s.strip_suffix("Gi") {
        (d, 1024.0 * 1024.0 * 1024.0)
    } else if let Some(d) = s.strip_suffix('m') {
        (d, 0.001)
    } else {
        (s, 1.0)
    };
    digits
        .parse::<f64>()
        .unwrap_or_else(|e| panic!("quantity {s}: {e}"))
        * scale
}

#[test]
fn resources_are_requested_and_limited() {
    let deploy = object("Deployment");
    let r = &server_container(&deploy)["resources"];
    for what in ["cpu", "memory"] {
        let request = quantity(&r["requests"][what]);
        let limit = quantity(&r["limits"][what]);
        assert!(
            request > 0.0 && limit >= request,
            "{what}: {request} / {limit}"
        );
    }
    // The default model is resident at about 270 MiB under load; a smaller request would let
    // the scheduler pack pods onto memory they then use anyway.
    assert!(quantity(&r["requests"]["memory"]) >= 256.0 * 1024.0 * 1024.0);
}

#[test]
fn the_grace_period_covers_the_servers_drain() {
    let deploy = object("Deployment");
    let pod = pod_spec(&deploy);
    let grace = int_at(&pod["terminationGracePeriodSeconds"], "grace period");
    let pre_stop = &server_container(&deploy)["lifecycle"]["preStop"];
    let pause = match pre_stop["exec"]["command"].as_sequence() {
        Some(cmd) => {
            assert_eq!(cmd.first().and_then(Value::as_str), Some("sleep"));
            str_at(&cmd[1], "sleep seconds")
                .parse::<u64>()
                .expect("seconds")
        }
        None => 0,
    };
    let drain = drain_seconds(&config_from(&configmap_vars()));
    assert!(
        grace >= pause + drain,
        "terminationGracePeriodSeconds {grace} < preStop {pause} s + drain {drain} s"
    );
    // The defaults must be covered too, for a ConfigMap that drops the timeouts.
    let defaults = drain_seconds(&config_from(&BTreeMap::new()));
    assert!(grace >= pause + defaults, "{grace} < {pause} + {defaults}");
}

#[test]
fn the_api_key_comes_only_from_an_optional_secret() {
    let deploy = object("Deployment");
    let env = server_container(&deploy)["env"]
        .as_sequence()
        .cloned()
        .unwrap_or_default();
    let known = args_by_env();
    for var in &env {
        let name = str_at(&var["name"], "env name");
        assert!(known.contains_key(name), "{name} is not a server variable");
    }
    let key = env
        .iter()
        .find(|v| v["name"] == "MAPMAE_API_KEY")
        .expect("MAPMAE_API_KEY");
    assert!(key["value"].is_null(), "the key is written in the manifest");
    assert_eq!(key["valueFrom"]["secretKeyRef"]["optional"], true);
}

fn labels(v: &Value) -> BTreeMap<String, String> {
    v.as_mapping()
        .map(|m| {
            m.iter()
                .map(|(k, v)| (str_at(k, "label").into(), str_at(v, "label").into()))
                .collect()
        })
        .unwrap_or_default()
}

/// Whether a selector's labels all appear on the pods.
fn selects(selector: &BTreeMap<String, String>, pods: &BTreeMap<String, String>) -> bool {
    !selector.is_empty() && selector.iter().all(|(k, v)| pods.get(k) == Some(v))
}

#[test]
fn the_autoscaler_budget_and_service_all_select_the_deployment() {
    let deploy = object("Deployment");
    let name = str_at(&deploy["metadata"]["name"], "Deployment name");
    let pods = labels(&deploy["spec"]["template"]["metadata"]["labels"]);
    let deploy_selector = labels(&deploy["spec"]["selector"]["matchLabels"]);
    assert!(
        selects(&deploy_selector, &pods),
        "the Deployment does not select its own pods"
    );

    let hpa = object("HorizontalPodAutoscaler");
    let target = &hpa["spec"]["scaleTargetRef"];
    assert_eq!(target["kind"], "Deployment");
    assert_eq!(target["apiVersion"], deploy["apiVersion"]);
    assert_eq!(target["name"], name);
    let min = int_at(&hpa["spec"]["minReplicas"], "minReplicas");
    let max = int_at(&hpa["spec"]["maxReplicas"], "maxReplicas");
    assert!(min >= 2 && max > min, "replicas {min}..{max}");
    let metrics = hpa["spec"]["metrics"].as_sequence().expect("metrics");
    assert!(
        metrics
            .iter()
            .any(|m| m["resource"]["name"] == "cpu"
                && m["resource"]["target"]["type"] == "Utilization"),
        "the autoscaler does not scale on CPU utilisation"
    );

    let pdb = object("PodDisruptionBudget");
    assert_eq!(
        labels(&pdb["spec"]["selector"]["matchLabels"]),
        deploy_selector
    );
    let min_available = int_at(&pdb["spec"]["minAvailable"], "minAvailable");
    assert!(
        min_available >= 1 && min_available < min,
        "minAvailable {min_available} must leave a drain possible at {min} replicas"
    );

    let svc = object("Service");
    assert!(selects(&labels(&svc["spec"]["selector"]), &pods));
    let port_names: Vec<&Value> = server_container(&deploy)["ports"]
        .as_sequence()
        .expect("ports")
        .iter()
        .map(|p| &p["name"])
        .collect();
    for p in svc["spec"]["ports"].as_sequence().expect("service ports") {
        assert!(
            port_names.contains(&&p["targetPort"]),
            "Service targets {:?}, not a container port",
            p["targetPort"]
        );
    }
}

/// Compose durations as written here: `80s`, `1m30s`.
fn compose_seconds(s: &str) -> u64 {
    let mut total = 0;
    let mut digits = String::new();
    for ch in s.chars() {
        match ch {
            '0'..='9' => digits.push(ch),
            'm' | 's' | 'h' => {
                let n: u64 = digits.parse().unwrap_or_else(|_| panic!("duration {s}"));
                total += n * match ch {
                    'h' => 3600,
                    'm' => 60,
                    _ => 1,
                };
                digits.clear();
            }
            _ => panic!("duration {s}"),
        }
    }
    assert!(digits.is_empty(), "duration {s} lacks a unit");
    total
}

#[test]
fn compose_runs_three_checked_replicas_behind_a_loopback_balancer() {
    let path = docker_dir().join("compose.yaml");
    let docs = load(&path);
    assert_eq!(docs.len(), 1);
    let services = &docs[0]["services"];
    let server = &services["mapmae"];
    assert_eq!(int_at(&server["deploy"]["replicas"], "replicas"), 3);
    let check: Vec<&str> = server["healthcheck"]["test"]
        .as_sequence()
        .expect("healthcheck test")
        .iter()
        .map(|v| str_at(v, "healthcheck"))
        .collect();
    assert!(
        check.iter().any(|a| a.ends_with(":8080/live")),
        "the container check is not /live: {check:?}"
    );
    assert_eq!(server["read_only"], true);
    let vars: BTreeMap<String, String> = server["environment"]
        .as_mapping()
        .expect("environment")
        .iter()
        .map(|(k, v)| (str_at(k, "var").into(), str_at(v, "value").into()))
        .collect();
    let config = config_from(&vars);
    let grace = compose_seconds(str_at(&server["stop_grace_period"], "stop_grace_period"));
    assert!(
        grace >= drain_seconds(&config),
        "stop_grace_period {grace} s"
    );
    assert!(server["ports"].is_null(), "replicas are published directly");

    // The balancer: published on the host's loopback only, and checking readiness.
    let lb = &services["lb"];
    for port in lb["ports"].as_sequence().expect("lb ports") {
        let port = str_at(port, "port");
        assert!(
            port.starts_with("127.0.0.1:"),
            "{port} is published beyond loopback"
        );
    }
    let cfg = std::fs::read_to_string(docker_dir().join("haproxy.cfg")).expect("haproxy.cfg");
    let directive = |d: &str| {
        cfg.lines()
            .any(|l| l.split_whitespace().eq(d.split_whitespace()))
    };
    assert!(
        directive("option httpchk GET /health"),
        "HAProxy does not check /health"
    );
    let starts = |d: &str| {
        cfg.lines().any(|l| {
            let words: Vec<&str> = l.split_whitespace().collect();
            words.starts_with(&d.split_whitespace().collect::<Vec<_>>())
        })
    };
    assert!(
        starts("server-template mapmae 3 mapmae:8080"),
        "HAProxy does not balance over the three replicas"
    );

    // The engines' own readings, where they are installed.
    let haproxy = Command::new("haproxy").arg("-v").output();
    if haproxy.is_ok_and(|o| o.status.success()) {
        let out = Command::new("haproxy")
            .arg("-c")
            .arg("-f")
            .arg(docker_dir().join("haproxy.cfg"))
            .output()
            .expect("haproxy -c");
        assert!(
            out.status.success(),
            "haproxy -c: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        eprintln!(
            "note: haproxy is not installed here, so haproxy.cfg was not checked by `haproxy -c`"
        );
    }
    let compose = Command::new("docker").args(["compose", "version"]).output();
    if compose.is_ok_and(|o| o.status.success()) {
        let out = Command::new("docker")
            .args(["compose", "-f"])
            .arg(&path)
            .args(["config", "--quiet"])
            .output()
            .expect("docker compose config");
        assert!(
            out.status.success(),
            "docker compose config: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        eprintln!(
            "note: `docker compose` is not installed here, so compose.yaml was checked by the \
             parse above only, not by `docker compose config`"
        );
    }
}

#[test]
fn compose_durations_are_read() {
    assert_eq!(compose_seconds("80s"), 80);
    assert_eq!(compose_seconds("1m30s"), 90);
}
