//! The container and fleet files as outside tools read them: the Kubernetes manifests in
//! `deploy/` against the API's schemas, offline (PyPI `kubernetes-validate`, which bundles
//! them), and the ConfigMap's `swpd.toml` against swpd's own configuration.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The Kubernetes version the manifests are checked against.
const KUBERNETES: &str = "1.30.0";

fn manifests() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    files
}

/// `kubernetes-validate --strict` on `files`: whether they pass, and what it said.
fn validate(files: &[PathBuf]) -> Option<(bool, String)> {
    let run = Command::new("kubernetes-validate").args(["-k", KUBERNETES, "--strict"]).args(files).output();
    match run {
        Ok(o) => Some((
            o.status.success(),
            format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)),
        )),
        Err(_) => {
            let need = "SWP_REQUIRE_KUBERNETES_VALIDATE";
            assert!(!common::required(need), "{need}=1 but `kubernetes-validate` is not installed");
            eprintln!(
                "skipping the manifests' check: `kubernetes-validate` not found (pip install kubernetes-validate)"
            );
            None
        }
    }
}

/// Every manifest passes the schemas strictly (no field the API does not have), and one with a
/// wrong type does not: the check can fail.
#[test]
fn the_manifests_validate_against_the_kubernetes_schemas() {
    let files = manifests();
    let names: Vec<_> = files.iter().map(|f| f.file_name().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["configmap.yaml", "secret.yaml", "service.yaml", "statefulset.yaml"]);
    let Some((ok, said)) = validate(&files) else { return };
    assert!(ok, "{said}");
    let broken = tempfile::tempdir().unwrap();
    let bad = broken.path().join("statefulset.yaml");
    let text = std::fs::read_to_string(&files[3]).unwrap();
    std::fs::write(&bad, text.replace("replicas: 2", "replicas: two")).unwrap();
    let (ok, said) = validate(&[bad]).unwrap();
    assert!(!ok, "a StatefulSet with `replicas: two` passed: {said}");
}

/// The ConfigMap's `swpd.toml` is a configuration swpd accepts (with the token the Secret
/// gives it), serving beyond loopback with metrics, autosave and restore on; the pod's
/// termination grace period leaves room for swpd's own.
#[test]
fn the_configmap_holds_a_config_swpd_accepts() {
    let yaml = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/configmap.yaml")).unwrap();
    let block: Vec<&str> = yaml
        .lines()
        .skip_while(|l| l.trim() != "swpd.toml: |")
        .skip(1)
        .take_while(|l| l.starts_with("    ") || l.is_empty())
        .map(|l| l.strip_prefix("    ").unwrap_or(l))
        .collect();
    let mut config: swp::service::Config = toml::from_str(&block.join("\n")).unwrap();
    assert!(config.check().is_err(), "beyond loopback, swpd needs the Secret's token");
    config.token = Some("from the Secret".into());
    config.check().unwrap();
    assert!(config.metrics_listen.is_some_and(|a| a.port() == 9090));
    assert_eq!(config.snapshots.dir.as_deref(), Some(Path::new("/var/lib/swpd")));
    assert!(config.snapshots.restore);
    let pod = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/statefulset.yaml")).unwrap();
    let grace: f64 = pod
        .lines()
        .find_map(|l| l.trim().strip_prefix("terminationGracePeriodSeconds:"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(
        grace > config.shutdown_grace_seconds,
        "the pod is killed at {grace} s, before swpd's {} s drain",
        config.shutdown_grace_seconds
    );
}
