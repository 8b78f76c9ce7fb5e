//! `girl fit --solver sigma-girl`, `girl fit --gradients` and `girl cluster`, end to end on
//! files this test writes: per-episode gradient samples with a planted structure (an exact
//! zero-gradient direction per intention), and broken files.

use std::path::Path;

mod common;

use common::{assert_fails, fixtures, girl, scratch, stderr, stdout, stdout_json as json};

/// A `.npy` (format 1.0, little-endian float64, C order) of `shape` holding `values`, written
/// by hand from the format's specification.
fn npy_bytes(shape: &[usize], values: &[f64]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for v in values {
        out.extend(v.to_le_bytes());
    }
    out
}

fn write_npy(dir: &Path, name: &str, shape: &[usize], values: &[f64]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, npy_bytes(shape, values)).unwrap();
    p.display().to_string()
}

/// splitmix64 and Box–Muller: a reproducible standard normal stream for the planted data.
struct Normal(u64);

impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn sample(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// `n` per-episode samples (C order `[i][p][r]`) of a random `d × q` Jacobian `D` with
/// `D w = 0` exactly (each row projected off `w`), plus independent N(0, noise²) entries.
fn planted_samples(w: &[f64], d: usize, n: usize, noise: f64, rng: &mut Normal) -> Vec<f64> {
    let q = w.len();
    let ww: f64 = w.iter().map(|x| x * x).sum();
    let mut jac = vec![0.0; d * q];
    for p in 0..d {
        let row: Vec<f64> = (0..q).map(|_| 2.0 * rng.uniform() - 1.0).collect();
        let dw: f64 = row.iter().zip(w).map(|(a, b)| a * b).sum();
        for r in 0..q {
            jac[p * q + r] = row[r] - dw * w[r] / ww;
        }
    }
    let mut values = Vec::with_capacity(n * d * q);
    for _ in 0..n {
        for p in 0..d {
            for r in 0..q {
                values.push(jac[p * q + r] + noise * rng.sample());
            }
        }
    }
    values
}

const INTENTIONS: [[f64; 3]; 3] = [[0.7, 0.2, 0.1], [0.1, 0.1, 0.8], [0.2, 0.6, 0.2]];

/// Nine agents, three per intention, interleaved (agent j pursues intention j mod 3).
fn planted_files(dir: &Path) -> (Vec<String>, Vec<usize>) {
    let mut rng = Normal(2026);
    let (d, n) = (6, 200);
    let mut files = Vec::new();
    let mut truth = Vec::new();
    for j in 0..9 {
        let c = j % 3;
        let v = planted_samples(&INTENTIONS[c], d, n, 0.5, &mut rng);
        files.push(write_npy(dir, &format!("agent{j}.npy"), &[n, d, 3], &v));
        truth.push(c);
    }
    (files, truth)
}

fn same_partition(a: &[usize], b: &[usize]) -> bool {
    (0..a.len()).all(|i| (0..a.len()).all(|j| (a[i] == a[j]) == (b[i] == b[j])))
}

fn usize_list(v: &serde_json::Value) -> Vec<usize> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect()
}

#[test]
fn cluster_recovers_a_planted_partition_from_gradient_files() {
    let dir = scratch("planted");
    let (files, truth) = planted_files(&dir);
    for covariance in ["sample", "ledoit-wolf"] {
        let mut args = vec![
            "cluster",
            "--clusters",
            "3",
            "--covariance",
            covariance,
            "--json",
        ];
        args.push("--gradients");
        args.extend(files.iter().map(String::as_str));
        let v = json(&girl(&args));
        let labels = usize_list(&v["labels"]);
        assert!(same_partition(&labels, &truth), "{covariance}: {labels:?}");
        // Clusters are numbered by their first agent: agents 0, 1, 2 open clusters 0, 1, 2.
        assert_eq!(&labels[..3], &[0, 1, 2]);
        let weights = v["weights"].as_array().unwrap();
        assert_eq!(weights.len(), 3);
        for (k, w) in INTENTIONS.iter().enumerate() {
            for r in 0..3 {
                let got = weights[k][r].as_f64().unwrap();
                assert!(
                    (got - w[r]).abs() < 0.05,
                    "{covariance} cluster {k}: {got} vs {w:?}"
                );
            }
        }
        let assignments = v["assignments"].as_array().unwrap();
        assert_eq!(assignments.len(), 9);
        for (j, row) in assignments.iter().enumerate() {
            let row: Vec<f64> = row
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            assert_eq!(row.len(), 3);
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            assert!(row[labels[j]] > 0.99, "agent {j}: {row:?}");
        }
        assert!(v["loss"].as_f64().unwrap() >= 0.0);
        assert!(v["iterations"].as_u64().unwrap() >= 1);
        assert_eq!(v["termination"], "converged");
        assert_eq!(v["covariance"], covariance);
        assert_eq!(v["agents"].as_array().unwrap().len(), 9);
        assert_eq!(v["agents"][4].as_str().unwrap(), files[4]);
    }
    // The human report names every agent's cluster.
    let mut args = vec!["cluster", "--clusters", "3", "--gradients"];
    args.extend(files.iter().map(String::as_str));
    let text = stdout(&girl(&args));
    assert!(text.contains("3 intentions among 9 agents"), "{text}");
    assert!(text.contains("converged"), "{text}");
    assert!(text.contains("agent8.npy"), "{text}");
}

#[test]
fn fit_on_gradient_files_with_every_solver() {
    let dir = scratch("fit");
    let mut rng = Normal(7);
    let (d, n) = (6, 400);
    let w = INTENTIONS[0];
    let v = planted_samples(&w, d, n, 0.5, &mut rng);
    let file = write_npy(&dir, "grads.npy", &[n, d, 3], &v);
    let sigma = json(&girl(&[
        "fit",
        "--gradients",
        &file,
        "--solver",
        "sigma-girl",
        "--json",
    ]));
    assert_eq!(sigma["algorithm"], "sigma-girl");
    assert_eq!(sigma["n_episodes"], n);
    assert!(sigma.get("estimator").is_none() && sigma.get("gamma").is_none());
    assert_eq!(sigma["gradients"].as_str().unwrap(), file);
    // dof = d − (k − 1) = 6 − 2 with every feature kept.
    assert_eq!(sigma["dof"], 4);
    assert_eq!(sigma["diagnostics"]["dof"], 4);
    let t = sigma["statistic"].as_f64().unwrap();
    let p = sigma["p_value"].as_f64().unwrap();
    assert!(t >= 0.0 && (0.0..=1.0).contains(&p));
    assert!(sigma["p_value_reason"].is_null());
    assert!(sigma["diagnostics"]["starts"].as_array().unwrap().len() >= 3);
    for solver in ["sigma-girl", "girl", "pgirl"] {
        let v = json(&girl(&[
            "fit",
            "--gradients",
            &file,
            "--solver",
            solver,
            "--json",
        ]));
        let got: Vec<f64> = v["weights"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for r in 0..3 {
            assert!((got[r] - w[r]).abs() < 0.05, "{solver}: {got:?} vs {w:?}");
        }
        if solver != "sigma-girl" {
            assert!(v.get("statistic").is_none(), "{solver}");
        }
    }
    // The diagonal covariance gives a statistic but no p-value, and says why.
    let diag = json(&girl(&[
        "fit",
        "--gradients",
        &file,
        "--solver",
        "sigma-girl",
        "--covariance",
        "diagonal",
        "--json",
    ]));
    assert!(diag["p_value"].is_null());
    assert!(
        diag["p_value_reason"]
            .as_str()
            .unwrap()
            .contains("diagonal")
    );
    // In words.
    let text = stdout(&girl(&[
        "fit",
        "--gradients",
        &file,
        "--solver",
        "sigma-girl",
    ]));
    assert!(
        text.contains("chi-square test with 4 degrees of freedom: p-value"),
        "{text}"
    );
    assert!(text.contains("Σ-GIRL statistic T ="), "{text}");
    let text = stdout(&girl(&[
        "fit",
        "--gradients",
        &file,
        "--solver",
        "sigma-girl",
        "--covariance",
        "diagonal",
    ]));
    assert!(text.contains("chi-square test: not applicable"), "{text}");
}

#[test]
fn sigma_girl_on_demonstrations_reports_the_test() {
    let lqr2 = fixtures().join("lqr2");
    let demos = lqr2.join("demos.csv").display().to_string();
    let policy = lqr2.join("policy.json").display().to_string();
    let base = [
        "fit",
        "--demos",
        &demos,
        "--policy",
        &policy,
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
    ];
    let mut args = base.to_vec();
    args.extend([
        "--solver",
        "sigma-girl",
        "--covariance",
        "ledoit-wolf",
        "--json",
    ]);
    let v = json(&girl(&args));
    assert_eq!(v["algorithm"], "sigma-girl");
    assert_eq!(v["estimator"], "gb");
    assert_eq!(v["diagnostics"]["mode"], "sigma");
    assert_eq!(v["diagnostics"]["covariance"], "ledoit-wolf");
    assert!(v["diagnostics"]["shrinkage"].as_f64().is_some());
    assert!(v["statistic"].as_f64().is_some());
    assert!(v.get("dof").is_some() && v.get("p_value").is_some());
    let sum: f64 = v["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .sum();
    assert!((sum - 1.0).abs() < 1e-12);
    // --covariance belongs to Σ-GIRL.
    let mut args = base.to_vec();
    args.extend(["--covariance", "sample"]);
    assert_fails(
        &girl(&args),
        &["--covariance applies only to --solver sigma-girl"],
    );
    let mut args = base.to_vec();
    args.extend(["--solver", "sigma-girl", "--covariance", "shrunk"]);
    assert_fails(
        &girl(&args),
        &["unknown --covariance 'shrunk'", "ledoit-wolf"],
    );
    let mut args = base.to_vec();
    args.extend(["--solver", "lstd"]);
    assert_fails(&girl(&args), &["unknown solver 'lstd'", "sigma-girl"]);
}

#[test]
fn bad_gradient_files_are_clean_errors() {
    let dir = scratch("bad");
    let flat = write_npy(&dir, "flat.npy", &[4, 3], &[1.0; 12]);
    let empty = write_npy(&dir, "empty.npy", &[0, 2, 2], &[]);
    let mut nan = vec![1.0; 2 * 2 * 2];
    nan[5] = f64::NAN;
    let nan = write_npy(&dir, "nan.npy", &[2, 2, 2], &nan);
    let truncated = dir.join("truncated.npy");
    let full = npy_bytes(&[3, 2, 2], &[1.0; 12]);
    std::fs::write(&truncated, &full[..full.len() - 8]).unwrap();
    let truncated = truncated.display().to_string();
    let pickle = dir.join("pickle.npy");
    std::fs::write(&pickle, b"\x80\x04\x95 not an array").unwrap();
    let pickle = pickle.display().to_string();
    let garbage = dir.join("garbage.npy");
    std::fs::write(&garbage, b"episode,step\n1,2\n").unwrap();
    let garbage = garbage.display().to_string();
    let missing = dir.join("missing.npy").display().to_string();
    let cases: [(&str, &[&str]); 7] = [
        (&flat, &["flat.npy", "3-D array", "[4, 3]"]),
        (&empty, &["empty.npy", "empty"]),
        (
            &nan,
            &["nan.npy", "non-finite", "episode 1, parameter 0, feature 1"],
        ),
        (&truncated, &["truncated.npy"]),
        (&pickle, &["pickle.npy", "pickle"]),
        (&garbage, &["garbage.npy"]),
        (&missing, &["missing.npy"]),
    ];
    for (file, fragments) in cases {
        assert_fails(
            &girl(&["fit", "--gradients", file, "--solver", "sigma-girl"]),
            fragments,
        );
        assert_fails(
            &girl(&["cluster", "--clusters", "1", "--gradients", file]),
            fragments,
        );
    }

    // Usage errors.
    let mut rng = Normal(3);
    let ok = write_npy(
        &dir,
        "ok.npy",
        &[20, 3, 2],
        &planted_samples(&[0.5, 0.5], 3, 20, 0.1, &mut rng),
    );
    let other_q = write_npy(
        &dir,
        "q3.npy",
        &[20, 3, 3],
        &planted_samples(&[0.3, 0.3, 0.4], 3, 20, 0.1, &mut rng),
    );
    assert_fails(
        &girl(&["cluster", "--clusters", "1", "--gradients", &ok, &other_q]),
        &["q3.npy has 3 reward features", "ok.npy has 2"],
    );
    assert_fails(
        &girl(&["cluster", "--clusters", "3", "--gradients", &ok, &ok]),
        &["--clusters must be between 1 and the number of agents (2), got 3"],
    );
    assert_fails(
        &girl(&[
            "fit",
            "--gradients",
            &ok,
            "--solver",
            "girl",
            "--girl-mode",
            "reestimate",
        ]),
        &["--girl-mode reestimate", "--gradients"],
    );
    assert_fails(
        &girl(&["fit", "--gradients", &ok, "--selection", "max-expert-value"]),
        &["max-expert-value needs demonstrations"],
    );
    assert_fails(
        &girl(&["cluster", "--clusters", "1", "--agent", "demos.csv"]),
        &["must be DEMOS:POLICY"],
    );
    // --gradients replaces --demos, --policy, --estimator and --gamma (a usage error, exit 2).
    let o = girl(&["fit", "--gradients", &ok, "--demos", "x.csv"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = girl(&["fit", "--solver", "sigma-girl"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn cluster_from_demonstrations_and_policies() {
    // Two copies of one agent with K = 1: the pooled loss is twice the agent's Σ-GIRL loss, so
    // the cluster's weights are `girl fit --solver sigma-girl`'s on the same files.
    let lqr2 = fixtures().join("lqr2");
    let demos = lqr2.join("demos.csv").display().to_string();
    let policy = lqr2.join("policy.json").display().to_string();
    let a = format!("{demos}:{policy}");
    let v = json(&girl(&[
        "cluster",
        "--clusters",
        "1",
        "--gamma",
        "0.9",
        "--agent",
        &a,
        &a,
        "--json",
    ]));
    assert_eq!(usize_list(&v["labels"]), vec![0, 0]);
    assert_eq!(v["agents"][1].as_str().unwrap(), a);
    let fit = json(&girl(&[
        "fit",
        "--demos",
        &demos,
        "--policy",
        &policy,
        "--estimator",
        "gb",
        "--gamma",
        "0.9",
        "--solver",
        "sigma-girl",
        "--covariance",
        "ledoit-wolf",
        "--json",
    ]));
    for r in 0..2 {
        let (c, f) = (
            v["weights"][0][r].as_f64().unwrap(),
            fit["weights"][r].as_f64().unwrap(),
        );
        assert!((c - f).abs() < 1e-4, "cluster {c} vs fit {f}");
    }
    // The loss is the sum of both agents' statistics.
    let t = fit["statistic"].as_f64().unwrap();
    let loss = v["loss"].as_f64().unwrap();
    assert!(
        (loss - 2.0 * t).abs() <= 1e-6 * (1.0 + t),
        "{loss} vs 2 × {t}"
    );
}

/// CRC-32 (IEEE, reflected, polynomial 0xEDB88320), bit by bit, for the zip writer below.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A `.npz`: a zip archive with one stored (uncompressed) entry `name`, written by hand from
/// the zip specification (local header, data, central directory, end record).
fn npz_bytes(name: &str, data: &[u8]) -> Vec<u8> {
    let (crc, size, n) = (crc32(data), data.len() as u32, name.len() as u16);
    let mut out = Vec::new();
    out.extend(0x0403_4b50u32.to_le_bytes());
    for v in [20u16, 0, 0, 0, 0] {
        out.extend(v.to_le_bytes()); // version, flags, method (stored), time, date
    }
    out.extend(crc.to_le_bytes());
    out.extend(size.to_le_bytes());
    out.extend(size.to_le_bytes());
    out.extend(n.to_le_bytes());
    out.extend(0u16.to_le_bytes());
    out.extend(name.as_bytes());
    out.extend(data);
    let central = out.len() as u32;
    out.extend(0x0201_4b50u32.to_le_bytes());
    for v in [20u16, 20, 0, 0, 0, 0] {
        out.extend(v.to_le_bytes()); // made by, needed, flags, method, time, date
    }
    out.extend(crc.to_le_bytes());
    out.extend(size.to_le_bytes());
    out.extend(size.to_le_bytes());
    for v in [n, 0, 0, 0, 0] {
        out.extend(v.to_le_bytes()); // name, extra, comment, disk, internal attributes
    }
    out.extend(0u32.to_le_bytes()); // external attributes
    out.extend(0u32.to_le_bytes()); // offset of the local header
    out.extend(name.as_bytes());
    let central_size = out.len() as u32 - central;
    out.extend(0x0605_4b50u32.to_le_bytes());
    for v in [0u16, 0, 1, 1] {
        out.extend(v.to_le_bytes());
    }
    out.extend(central_size.to_le_bytes());
    out.extend(central.to_le_bytes());
    out.extend(0u16.to_le_bytes());
    out
}

/// `girl fit --gradients` and `girl cluster` read gradient files within `--max-memory`: a
/// 20 × 3 × 2 array (1088 bytes as `.npy`, twice that once decoded) is refused under a 1 KiB
/// limit with a message naming the flag, before anything is decoded, and read under 1 MiB;
/// the same for the `.npz` form, whose declared entry size is checked.
#[test]
fn gradient_files_are_read_within_max_memory() {
    let dir = scratch("max-memory");
    let mut rng = Normal(11);
    let values = planted_samples(&[0.5, 0.5], 3, 20, 0.1, &mut rng);
    let npy = write_npy(&dir, "g.npy", &[20, 3, 2], &values);
    let npz = dir.join("g.npz");
    std::fs::write(
        &npz,
        npz_bytes("gradients.npy", &npy_bytes(&[20, 3, 2], &values)),
    )
    .unwrap();
    let npz = npz.display().to_string();
    for file in [&npy, &npz] {
        let fit = |limit: &str| {
            girl(&[
                "fit",
                "--gradients",
                file,
                "--solver",
                "sigma-girl",
                "--json",
                "--max-memory",
                limit,
            ])
        };
        let cluster = |limit: &str| {
            girl(&[
                "cluster",
                "--clusters",
                "1",
                "--gradients",
                file,
                file,
                "--json",
                "--max-memory",
                limit,
            ])
        };
        assert_fails(&fit("1K"), &["g.np", "limit", "--max-memory"]);
        assert_fails(&cluster("1K"), &["g.np", "limit", "--max-memory"]);
        let f = json(&fit("1M"));
        assert!(f["weights"].as_array().is_some_and(|w| w.len() == 2), "{f}");
        let c = json(&cluster("1M"));
        assert_eq!(usize_list(&c["labels"]), vec![0, 0], "{c}");
    }
}
