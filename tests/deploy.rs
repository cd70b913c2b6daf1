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
    // What the limits let swpd hold fits the pod's memory limit, a memory-backed /dev/shm
    // (which counts against it) included, and the shared memory fits that volume.
    let budget = swp::service::MemoryBudget::of(&config);
    let gib = |key: &str| -> u64 {
        let line = pod.lines().map(str::trim).find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no {key}"));
        line[key.len()..].trim().strip_suffix("Gi").unwrap().parse::<u64>().unwrap() << 30
    };
    // The limit is the second `memory:` (the first is the request).
    let limit_line = pod.lines().map(str::trim).filter(|l| l.starts_with("memory:")).nth(1).expect("a memory limit");
    let memory = limit_line["memory:".len()..].trim().strip_suffix("Gi").unwrap().parse::<u64>().unwrap() << 30;
    let shm = gib("sizeLimit:");
    assert!(budget.total() <= memory, "a budget of {budget} passes the pod's memory limit of {} MiB", memory >> 20);
    assert!(
        budget.shared_memory <= shm,
        "{} MiB of shared memory past /dev/shm's {} MiB",
        budget.shared_memory >> 20,
        shm >> 20
    );
    println!("budget {budget} within {} MiB", memory >> 20);
}

/// The pod runs the image's ENTRYPOINT as it is: a `command` would replace it, and `args`
/// would repeat its `--config`, which swpd refuses (so the pod would never start).
#[test]
fn the_pod_runs_the_images_entrypoint_with_the_configmap() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let pod = std::fs::read_to_string(root.join("deploy/statefulset.yaml")).unwrap();
    for key in ["command:", "args:"] {
        assert!(!pod.lines().any(|l| l.trim_start().starts_with(key)), "the pod sets `{key}`");
    }
    let dockerfile = std::fs::read_to_string(root.join("Dockerfile")).unwrap();
    let entry = dockerfile.lines().find_map(|l| l.strip_prefix("ENTRYPOINT ")).expect("an ENTRYPOINT");
    let argv: Vec<String> = serde_json::from_str(entry).unwrap();
    assert_eq!(argv, ["/usr/local/bin/swpd", "--config", "/etc/swpd/swpd.toml"]);
    assert!(pod.contains("mountPath: /etc/swpd\n"), "the ConfigMap is mounted where the ENTRYPOINT reads it");
    // swpd refuses a second --config: what `args` repeating it would do.
    let twice =
        Command::new(env!("CARGO_BIN_EXE_swpd")).args(["--config", "a.toml", "--config", "b.toml"]).output().unwrap();
    assert_eq!(twice.status.code(), Some(2), "{}", String::from_utf8_lossy(&twice.stderr));
}
