use robotarium::barrier::{Barrier, Boundary};
use std::io::BufRead;
fn main() {
    let b = Barrier::robotarium(Boundary { x_min: -1.5, x_max: 1.5, y_min: -1.0, y_max: 1.0 });
    let f = std::fs::File::open(std::env::args().nth(1).unwrap()).unwrap();
    let tols: Vec<String> = std::env::args().skip(2).collect();
    let lines: Vec<String> = std::io::BufReader::new(f).lines().map(|l| l.unwrap()).collect();
    for t in &tols {
        let (mut dc, mut dl, mut dot, mut cc, mut ll, mut n, mut err) = (0.0, 0.0, 0.0, 0.0, 0.0, 0, 0.0);
        let t0 = std::time::Instant::now();
        for line in &lines {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            let g = |k: &str| -> Vec<[f64; 2]> { v[k].as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()]).collect() };
            let (dxi, x, u) = (g("dxi"), g("x"), g("u"));
            std::env::remove_var("XTOL");
            let ex = b.filter_with(&dxi, &x, false).unwrap().velocities;
            std::env::set_var("XTOL", t);
            let lo = b.filter_with(&dxi, &x, true).unwrap().velocities;
            for i in 0..u.len() {
                let c = [u[i][0] - ex[i][0], u[i][1] - ex[i][1]];
                let l = [lo[i][0] - ex[i][0], lo[i][1] - ex[i][1]];
                dc += c[0].hypot(c[1]); dl += l[0].hypot(l[1]);
                dot += c[0] * l[0] + c[1] * l[1]; cc += c[0] * c[0] + c[1] * c[1]; ll += l[0] * l[0] + l[1] * l[1];
                err += (u[i][0] - lo[i][0]).hypot(u[i][1] - lo[i][1]);
                n += 1;
            }
        }
        let n = n as f64;
        println!("{t}: cvx-exact {:.3e} loose-exact {:.3e} cos {:.3} |cvx-loose| {:.3e} ({:.0} us/solve)", dc / n, dl / n, dot / (cc * ll).sqrt(), err / n, t0.elapsed().as_secs_f64() * 1e6 / lines.len() as f64);
    }
}
