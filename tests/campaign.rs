//! Robustness campaigns (issue 14): a campaign's rows equal the individual
//! `rftca simulate` runs of the same cases; a campaign killed mid-run resumes
//! with no case lost or run twice; a bad SPEC gets an error naming the field.

use rftca::airframe::Airframe;
use rftca::campaign::case::{Row, ThetaKind, cases, theta_kinds};
use rftca::campaign::spec::Spec;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const RFTCA: &str = env!("CARGO_BIN_EXE_rftca");

/// A small campaign: a loss pair, a rudder damage level and a stuck surface;
/// θ = 0, one θ on the sphere and the certified worst case; two scenarios, two
/// allocators, physical and ideal actuators; 8 s runs.
const SMALL: &str = r#"
name = "small"
duration = 8.0
seeds = [3]
scenarios = ["manoeuvres", "steps"]
allocators = ["rftca", "wls"]
actuators = ["physical", "ideal"]
[faults]
onsets = [2.0]
damage = [{ surface = 7, eff = [0.4] }]
stuck = [{ surface = 4, deg = 5.0 }]
[theta]
sphere = 1
worst = true
seed = 5
[criteria]
max_rms_ratio = 2.0
alpha_bound = 15.0
beta_bound = 5.0
max_saturation_s = 5.0
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rftca_campaign_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_spec(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn campaign(spec: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(RFTCA).arg("campaign").arg(spec).arg("--out").arg(out).args(extra).output().unwrap()
}

fn rows(table: &Path) -> Vec<Row> {
    let mut rd = csv::Reader::from_path(table).unwrap();
    let mut v: Vec<Row> = rd.deserialize().map(|r| r.unwrap()).collect();
    v.sort_by_key(|r| r.index);
    v
}

/// The `rftca simulate` flags of a row's case.
fn simulate_flags(r: &Row) -> Vec<String> {
    let (kind, rest) = r.fault.split_once(':').unwrap();
    let mut f = match kind {
        "loss" => vec![format!("--loss={}", rest.replace('+', ",")), format!("--onset={}", r.onset)],
        "damage" => vec![format!("--damage={}", rest.replace('@', ",")), format!("--onset={}", r.onset)],
        "stuck" => vec![format!("--stuck={},{}", rest.replace('@', ","), r.onset)],
        k => panic!("fault kind {k}"),
    };
    f.push(format!("--scenario={}", r.scenario));
    f.push(format!("--allocator={}", r.allocator));
    f.push(format!("--seed={}", r.seed));
    f.push(format!("--theta={}", r.theta.replace(';', ",")));
    if r.actuators == "ideal" {
        f.push("--ideal-actuators".into());
    }
    if r.fdi {
        f.push("--fdi".into());
    }
    f
}

/// Every row of a campaign equals `rftca simulate` of its case, bit for bit:
/// the faulty and fault-free RMS, the worst λ and the fallbacks, and the ratio
/// from simulate's two RMS. The worst-case θ lies on the sphere ‖θ‖ = ρ.
#[test]
fn campaign_rows_equal_individual_simulate_runs() {
    let dir = tmp("vs_simulate");
    let spec = write_spec(&dir, SMALL);
    let out = campaign(&spec, &dir.join("out"), &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = rows(&dir.join("out/rows.csv"));
    let af = Airframe::admire();
    // 2 fault sets × 3 θ (nominal, sphere, worst) × 2 scenarios × 2 allocators × 2 actuators.
    assert_eq!(table.len(), 48);
    // Every case against simulate would take a minute; one row in five covers
    // both fault kinds, both scenarios, allocators, actuators and all θ kinds.
    let picked: Vec<&Row> = table.iter().step_by(5).collect();
    for kind in ["nominal", "sphere00", "worst"] {
        assert!(picked.iter().any(|r| r.theta_kind == kind), "no {kind} row picked");
    }
    for r in picked {
        let sim_out = dir.join(format!("sim{}", r.index));
        let o = Command::new(RFTCA)
            .arg("simulate")
            .args(simulate_flags(r))
            .args(["--duration=8", "--out"])
            .arg(&sim_out)
            .stderr(Stdio::null())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}: {}", r.id, String::from_utf8_lossy(&o.stdout));
        let json = std::fs::read_dir(&sim_out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("summary_"))
            .unwrap();
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap();
        let rms = |i: usize| -> Vec<f64> { (0..3).map(|j| s[i]["rms"][j].as_f64().unwrap()).collect() };
        let (free, faulty) = (rms(0), rms(1));
        assert_eq!(faulty, [r.rms_alpha, r.rms_beta, r.rms_p], "{}", r.id);
        assert_eq!(free, [r.free_rms_alpha, r.free_rms_beta, r.free_rms_p], "{}", r.id);
        assert_eq!(s[1]["worst_lambda"].as_f64().unwrap(), r.worst_lambda, "{}", r.id);
        assert_eq!(s[1]["fallbacks"].as_u64().unwrap() as usize, r.fallbacks, "{}", r.id);
        let ratio = (0..3).map(|j| faulty[j] / free[j]).fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(ratio, r.rms_ratio, "{}", r.id);
        if r.theta_kind == "worst" {
            let th: Vec<f64> = r.theta.split(';').map(|v| v.parse().unwrap()).collect();
            let norm = th.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - af.rho).abs() < 1e-9, "{}: ‖θ‖ = {norm}", r.id);
        }
    }
    // The summary and its figures exist, and the verdict names both fault sets.
    let md = std::fs::read_to_string(dir.join("out/summary.md")).unwrap();
    assert!(md.contains("damage r eff 0.4") && md.contains("stuck rie at 5 deg"), "{md}");
    assert!(dir.join("out/histogram.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// SIGKILL a running campaign, then restart it: the final table has every case
/// once, and equals an uninterrupted run's, row for row; a torn last line (a
/// kill mid-write) is cut off and its case run again.
#[test]
fn a_killed_campaign_resumes_with_nothing_lost_or_doubled() {
    let dir = tmp("resume");
    let spec = write_spec(&dir, SMALL);
    let total =
        cases(&Spec::parse(&std::fs::read_to_string(&spec).unwrap(), false).unwrap(), &Airframe::admire()).len();
    let whole = dir.join("whole");
    assert!(campaign(&spec, &whole, &["--jobs", "2"]).status.success());
    let reference = rows(&whole.join("rows.csv"));
    assert_eq!(reference.len(), total);

    let part = dir.join("part");
    let table = part.join("rows.csv");
    let mut child = Command::new(RFTCA)
        .arg("campaign")
        .arg(&spec)
        .arg("--out")
        .arg(&part)
        .args(["--jobs", "2"])
        .stderr(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Kill as soon as some rows are in (polling, no timing asserted).
    let lines = |p: &Path| std::fs::read_to_string(p).map(|t| t.lines().count()).unwrap_or(0);
    while lines(&table) < 4 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let before = lines(&table).saturating_sub(1);
    assert!(before < total, "the campaign finished before the kill: make it longer");
    // A kill mid-write leaves a torn last line: simulate one.
    let mut text = std::fs::read(&table).unwrap();
    text.extend_from_slice(b"999,loss:1+2|t2|steps|wls|ide");
    std::fs::write(&table, &text).unwrap();

    let o = campaign(&spec, &part, &["--jobs", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let msg = String::from_utf8_lossy(&o.stderr);
    assert!(msg.contains(&format!("{} already done", before)), "{msg}");
    let resumed = rows(&table);
    let mut ids: Vec<&str> = resumed.iter().map(|r| r.id.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), resumed.len(), "a case appears twice");
    assert_eq!(resumed.len(), total, "a case is missing");
    assert_eq!(resumed, reference);
    // A third start runs nothing.
    let o = campaign(&spec, &part, &[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("{total} already done, 0 run")));
    let _ = std::fs::remove_dir_all(&dir);
}

fn spec_err(text: &str) -> String {
    let af = Airframe::admire();
    match Spec::parse(text, false) {
        Err(e) => e,
        Ok(s) => s.validate(&af).unwrap_err(),
    }
}

#[test]
fn a_bad_spec_gets_an_error_naming_the_field() {
    let e = spec_err(&SMALL.replace("sphere = 1", "spheres = 1"));
    assert!(e.contains("spheres"), "{e}");
    let e = spec_err(&SMALL.replace("seeds = [3]", "seeds = \"three\""));
    assert!(e.contains("seeds"), "{e}");
    let e = spec_err(&SMALL.replace("\"wls\"", "\"lsq\""));
    assert!(e.contains("allocators") && e.contains("lsq"), "{e}");
    let e = spec_err(&SMALL.replace("surface = 7", "surface = 9"));
    assert!(e.contains("faults.damage[0].surface") && e.contains("1..7"), "{e}");
    let e = spec_err(&SMALL.replace("eff = [0.4]", "eff = [1.4]"));
    assert!(e.contains("faults.damage[0].eff[0]"), "{e}");
    let e = spec_err(&SMALL.replace("deg = 5.0", "deg = 50.0"));
    assert!(e.contains("faults.stuck[0].deg"), "{e}");
    let e = spec_err(&SMALL.replace("onsets = [2.0]", "onsets = [9.0]"));
    assert!(e.contains("faults.onsets[0]"), "{e}");
    let e = spec_err(&SMALL.replace("max_rms_ratio = 2.0", "max_rms_ratio = -1"));
    assert!(e.contains("criteria.max_rms_ratio"), "{e}");
    let e = spec_err(&SMALL.replace("alpha_bound = 15.0\n", ""));
    assert!(e.contains("alpha_bound"), "{e}");
    // JSON too, and through the CLI (exit status, the file and the field).
    let dir = tmp("bad");
    let p = dir.join("bad.json");
    std::fs::write(&p, r#"{"name": "x", "seeds": [1], "scenarios": ["paper"], "allocators": ["rftca"], "bogus": 1}"#)
        .unwrap();
    let o = campaign(&p, &dir.join("out"), &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.json") && e.contains("bogus"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// θ samples: on the sphere ‖θ‖ = ρ, inside the ball ‖θ‖ < ρ, all distinct.
#[test]
fn theta_samples_lie_where_the_spec_says() {
    let af = Airframe::admire();
    let mut spec = Spec::parse(SMALL, false).unwrap();
    spec.theta.sphere = 25;
    spec.theta.inside = 25;
    let ks = theta_kinds(&spec, &af);
    let norm = |t: &[f64]| t.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (mut sphere, mut inside) = (vec![], vec![]);
    for k in &ks {
        match k {
            ThetaKind::Sphere(_, t) => sphere.push(t.clone()),
            ThetaKind::Inside(_, t) => inside.push(t.clone()),
            _ => {}
        }
    }
    assert_eq!((sphere.len(), inside.len()), (25, 25));
    assert!(sphere.iter().all(|t| t.len() == af.b_unc.len() && (norm(t) - af.rho).abs() < 1e-12));
    assert!(inside.iter().all(|t| norm(t) < af.rho));
    assert!(
        sphere.iter().chain(&inside).enumerate().all(|(i, a)| sphere.iter().chain(&inside).skip(i + 1).all(|b| a != b))
    );
}
