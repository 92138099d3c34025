//! Refit against rebuild over two animations (issue 11, section 3): a twisting, waving bunny and a cloth-like grid
//! sweeping through the conference room.
//!
//! Per frame, the same rays (one pinhole camera) are traced through two trees of the frame's geometry, one after
//! the other in each round: the tree built at frame 0 and refit every frame since (`refit`), and a fresh build
//! (`rebuild`). Reported: refit time, rebuild time (binary build plus the BVH8 collapse the default `wide` kernel
//! traces), the SAH cost of each tree and their ratio, and each tree's trace speed with the `wide` kernel on one
//! thread (thread CPU time, median of the rounds). The hits of both trees are checked to be identical.
//!
//! Then the update policy itself: the animation run with [`Bvh::update`] at several SAH-ratio thresholds, the
//! total of update and trace time per frame for the camera's rays.
//!
//! ```sh
//! cargo run --release --example refit_rebuild -- --out docs/refit
//! ```
//! writes `bunny.csv`, `conference.csv` and `policy.csv` into `--out` (scripts/refit_plot.py turns them into
//! docs/refit.md's table and plot). Needs ../shared/scenes (bunny and conference OBJ).

use glam::Vec3;
use raystream::bvh::{Bvh, UpdatePolicy};
use raystream::ray::{Hit, Ray};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

/// CPU time of this thread (`/proc/thread-self/schedstat`), so time other processes take on the shared cores is not
/// counted; wall-clock time where that file is missing.
fn thread_time() -> Duration {
    raystream::cputime::thread().unwrap_or_else(|| START.with(|s| s.elapsed()))
}

thread_local! {
    static START: std::time::Instant = std::time::Instant::now();
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = thread_time();
    let out = f();
    (out, (thread_time() - t0).as_secs_f64())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// A mesh: shared vertices and triangles.
struct Mesh {
    positions: Vec<Vec3>,
    indices: Vec<[u32; 3]>,
}

impl Mesh {
    fn load(path: &std::path::Path) -> Result<Mesh, String> {
        let scene = raystream::scene::Scene::from_obj(path).map_err(|e| e.to_string())?;
        Ok(Mesh { positions: scene.geometry.positions, indices: scene.geometry.indices })
    }

    fn triangles(&self, positions: &[Vec3]) -> Vec<[Vec3; 3]> {
        self.indices.iter().map(|t| t.map(|i| positions[i as usize])).collect()
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)))
    }
}

/// An animation: frame `f`'s triangles, and the camera that watches it.
struct Animation {
    name: &'static str,
    frames: usize,
    frame: Box<dyn Fn(usize) -> Vec<[Vec3; 3]>>,
    eye: Vec3,
    look_at: Vec3,
    fov_y: f32,
}

/// The bunny twisting about its vertical axis and waving, more each frame: after `frames` frames, a half turn
/// from its feet to its ears and a wave of a tenth of its height.
fn bunny(mesh: Mesh, frames: usize) -> Animation {
    let (lo, hi) = mesh.bounds();
    let (c, size) = ((lo + hi) * 0.5, (hi - lo).max_element());
    let frame = move |f: usize| {
        let s = f as f32 / frames as f32;
        let moved: Vec<Vec3> = mesh
            .positions
            .iter()
            .map(|&p| {
                let q = p - c;
                let h = (p.y - lo.y) / (hi.y - lo.y);
                let (sin, cos) = (std::f32::consts::PI * s * h).sin_cos();
                let twisted = Vec3::new(cos * q.x - sin * q.z, q.y, sin * q.x + cos * q.z);
                let wave = 0.1 * s * size * (6.0 * q.x / size + 4.0 * s).sin();
                c + twisted + Vec3::new(0.0, wave, 0.0)
            })
            .collect();
        mesh.triangles(&moved)
    };
    Animation {
        name: "bunny",
        frames,
        frame: Box::new(frame),
        eye: c + Vec3::new(0.4, 0.3, 1.6) * size,
        look_at: c,
        fov_y: 40.0,
    }
}

/// A cloth of `n` x `n` quads hanging across the conference room, waving, and swept from one end of the room to the
/// other over the animation; the room itself stays put.
fn cloth_in_conference(room: Mesh, n: u32, frames: usize) -> Animation {
    let (lo, hi) = room.bounds();
    let d = hi - lo;
    let static_tris = room.triangles(&room.positions);
    let frame = move |f: usize| {
        let s = f as f32 / frames.max(1) as f32;
        let x0 = lo.x + d.x * (0.1 + 0.8 * s);
        let mut tris = static_tris.clone();
        let at = |i: u32, j: u32| {
            let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
            let y = lo.y + d.y * (0.1 + 0.8 * v);
            let z = lo.z + d.z * (0.1 + 0.8 * u);
            let wave = 0.04 * d.x * (8.0 * u + 6.0 * s).sin() * (0.5 + 0.5 * v);
            Vec3::new(x0 + wave, y, z)
        };
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, e) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                tris.push([a, b, c]);
                tris.push([a, c, e]);
            }
        }
        tris
    };
    Animation {
        name: "conference",
        frames,
        frame: Box::new(frame),
        eye: Vec3::new(1500.0, 450.0, 500.0),
        look_at: Vec3::new(0.0, 100.0, -400.0),
        fov_y: 60.0,
    }
}

/// Primary rays of a `w` x `h` pinhole camera.
fn camera(a: &Animation, w: u32, h: u32) -> Vec<Ray> {
    let fwd = (a.look_at - a.eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let half = (a.fov_y.to_radians() * 0.5).tan();
    let aspect = w as f32 / h as f32;
    let mut rays = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0, 1.0 - (y as f32 + 0.5) / h as f32 * 2.0);
            let d = fwd + right * (u * half * aspect) + up * (v * half);
            rays.push(Ray { origin: a.eye, direction: d.normalize(), tnear: 0.0, tfar: f32::INFINITY });
        }
    }
    rays
}

fn trace(bvh: &Bvh, rays: &[Ray], hits: &mut [Hit]) -> f64 {
    timed(|| bvh.wide().intersect_batch(rays, hits)).1
}

struct Args {
    bunny: PathBuf,
    conference: PathBuf,
    frames: usize,
    rounds: usize,
    width: u32,
    height: u32,
    out: Option<PathBuf>,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        bunny: "../shared/scenes/bunny/bunny.obj".into(),
        conference: "../shared/scenes/conference/conference.obj".into(),
        frames: 12,
        rounds: 3,
        width: 320,
        height: 240,
        out: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or(format!("{k} needs a value"));
        match k.as_str() {
            "--bunny" => a.bunny = v()?.into(),
            "--conference" => a.conference = v()?.into(),
            "--frames" => a.frames = v()?.parse().map_err(|e| format!("--frames: {e}"))?,
            "--rounds" => a.rounds = v()?.parse().map_err(|e| format!("--rounds: {e}"))?,
            "--size" => {
                let s = v()?;
                let (w, h) = s.split_once('x').ok_or("--size WxH")?;
                a.width = w.parse().map_err(|e| format!("--size: {e}"))?;
                a.height = h.parse().map_err(|e| format!("--size: {e}"))?;
            }
            "--out" => a.out = Some(v()?.into()),
            _ => return Err(format!("unknown argument {k}")),
        }
    }
    Ok(a)
}

/// Per frame: refit and rebuild, timed and traced in each round; returns the CSV.
fn per_frame(a: &Animation, rays: &[Ray], rounds: usize) -> String {
    let mut csv = String::from(
        "frame,refit_s,rebuild_s,sah_refit,sah_rebuild,sah_ratio,mrays_refit,mrays_rebuild,speed_ratio,hit_rays,rays\n",
    );
    let first = (a.frame)(0);
    let mut refit = Bvh::build(&first);
    refit.wide();
    let mut hits_a = vec![Hit::NONE; rays.len()];
    let mut hits_b = vec![Hit::NONE; rays.len()];
    eprintln!("{}: {} triangles, {} rays, {} frames", a.name, first.len(), rays.len(), a.frames);
    for f in 0..=a.frames {
        let tris = (a.frame)(f);
        let (mut t_refit, mut t_rebuild, mut tr_a, mut tr_b) = (vec![], vec![], vec![], vec![]);
        let mut fresh = None;
        let mut sah_refit = 0.0;
        for _ in 0..rounds {
            // Refitting the same positions again is the same work and gives the same tree.
            let (s, t) = timed(|| refit.refit(&tris).expect("same triangles every frame"));
            sah_refit = s.sah_cost;
            t_refit.push(t);
            let (b, t) = timed(|| {
                let b = Bvh::build(&tris);
                b.wide();
                b
            });
            t_rebuild.push(t);
            tr_a.push(trace(&refit, rays, &mut hits_a));
            tr_b.push(trace(&b, rays, &mut hits_b));
            fresh = Some(b);
        }
        let fresh = fresh.expect("at least one round");
        for (i, (x, y)) in hits_a.iter().zip(&hits_b).enumerate() {
            assert!(x.t.to_bits() == y.t.to_bits() && x.prim == y.prim, "frame {f} ray {i}: {x:?} against {y:?}");
        }
        let hit = hits_a.iter().filter(|h| h.is_hit()).count();
        let sah_fresh = fresh.stats().sah_cost;
        let (ta, tb) = (median(tr_a), median(tr_b));
        let (ma, mb) = (rays.len() as f64 / ta / 1e6, rays.len() as f64 / tb / 1e6);
        let (rf, rb) = (median(t_refit), median(t_rebuild));
        let ratio = sah_refit / sah_fresh;
        let n = rays.len();
        writeln!(
            csv,
            "{f},{rf:.6},{rb:.6},{sah_refit:.3},{sah_fresh:.3},{ratio:.4},{ma:.4},{mb:.4},{:.4},{hit},{n}",
            ma / mb
        )
        .unwrap();
        eprintln!(
            "{} frame {f:3}: refit {:7.2} ms rebuild {:7.2} ms  SAH {sah_refit:7.2} / {sah_fresh:7.2} = {ratio:.3}  \
             Mrays/s {ma:.3} / {mb:.3} = {:.3}",
            a.name,
            rf * 1e3,
            rb * 1e3,
            ma / mb
        );
    }
    csv
}

/// The animation under [`Bvh::update`] at each threshold: per frame, update time plus the trace of `rays`.
fn policies(a: &Animation, rays: &[Ray]) -> String {
    let mut csv = String::from("animation,threshold,rebuilds,update_s,trace_s,total_s\n");
    let first = (a.frame)(0);
    let frames: Vec<Vec<[Vec3; 3]>> = (1..=a.frames).map(|f| (a.frame)(f)).collect();
    let mut hits = vec![Hit::NONE; rays.len()];
    for threshold in [0.0f32, 1.1, 1.25, 1.5, 2.0, f32::INFINITY] {
        let mut bvh = Bvh::build(&first);
        bvh.wide();
        let (mut rebuilds, mut update, mut tracing) = (0, 0.0, 0.0);
        for tris in &frames {
            let (r, t) = timed(|| bvh.update(tris, UpdatePolicy { max_sah_ratio: threshold }).expect("same triangles"));
            rebuilds += r.rebuilt() as usize;
            update += t;
            tracing += trace(&bvh, rays, &mut hits);
        }
        let n = frames.len() as f64;
        let (u, t) = (update / n, tracing / n);
        writeln!(csv, "{},{threshold},{rebuilds},{u:.6},{t:.6},{:.6}", a.name, u + t).unwrap();
        eprintln!(
            "{} threshold {threshold:>4}: {rebuilds:2} rebuilds, per frame update {:.2} ms + trace {:.2} ms",
            a.name,
            u * 1e3,
            t * 1e3
        );
    }
    csv
}

fn main() -> Result<(), String> {
    let args = args()?;
    let bunny_mesh = Mesh::load(&args.bunny).map_err(|e| format!("{e} (the bunny is in ../shared/scenes)"))?;
    let room = Mesh::load(&args.conference).map_err(|e| format!("{e} (the conference room is in ../shared/scenes)"))?;
    // One thread: the figures are per core, and the 2-core machine is shared.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().map_err(|e| e.to_string())?;
    pool.install(|| {
        let mut policy_csv = String::new();
        for (i, anim) in
            [bunny(bunny_mesh, args.frames), cloth_in_conference(room, 128, args.frames)].iter().enumerate()
        {
            let rays = camera(anim, args.width, args.height);
            let csv = per_frame(anim, &rays, args.rounds);
            let p = policies(anim, &rays);
            policy_csv.push_str(if i == 0 { &p } else { p.split_once('\n').map_or("", |x| x.1) });
            if let Some(dir) = &args.out {
                std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                let path = dir.join(format!("{}.csv", anim.name));
                std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
            }
        }
        if let Some(dir) = &args.out {
            let path = dir.join("policy.csv");
            std::fs::write(&path, policy_csv).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        Ok(())
    })
}
