//! `.ci/run` installs only what is missing: on a machine where the Vulkan
//! loader, lavapipe and GNU Octave are installed it never calls apt-get. The check is
//! run many times, since the race it replaced (a pipe under pipefail) failed
//! about 1 time in 75.

#[test]
fn ci_script_never_calls_apt_get_when_everything_is_installed() {
    let root = env!("CARGO_MANIFEST_DIR");
    let installed = std::process::Command::new("dpkg").args(["-s", "libvulkan1"]).output().is_ok_and(|o| o.status.success())
        && std::fs::read_dir("/usr/share/vulkan/icd.d")
            .is_ok_and(|d| d.filter_map(|e| e.ok()).any(|e| e.file_name().to_string_lossy().starts_with("lvp_icd")))
        && std::process::Command::new("sh").args(["-c", "command -v octave"]).output().is_ok_and(|o| o.status.success());
    if !installed {
        eprintln!("skipped: libvulkan1, lavapipe or octave is not installed here, so .ci/run would rightly install them");
        return;
    }
    // A fake apt-get first on PATH records any call.
    let scratch = tempfile::tempdir().unwrap();
    let dir = scratch.path();
    let marker = dir.join("called");
    let fake = dir.join("apt-get");
    std::fs::write(&fake, format!("#!/bin/sh\necho \"$@\" >> {}\nexit 1\n", marker.display())).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", dir.display(), std::env::var("PATH").unwrap_or_default());
    for _ in 0..50 {
        let o = std::process::Command::new("bash").arg(format!("{root}/.ci/run")).arg("--check-deps").env("PATH", &path).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "missing: nothing");
    }
    assert!(!marker.exists(), "apt-get was called: {}", std::fs::read_to_string(&marker).unwrap_or_default());
}
