// Temporary probe: the cylinder protocol on an FCC specimen (until the packer lands).
use dembond::experiments::cylinder::{CylinderTest, Specimen, run};
use dembond::experiments::specimens::fcc_block;
fn main() {
    let t = CylinderTest::preset("quick").unwrap();
    let r = t.particle_radius_m;
    let n = (2.0 * t.specimen_radius_m / (2.0 * 2f64.sqrt() * r)).ceil() as usize + 1;
    let nz = (t.specimen_height_m / (2.0 * 2f64.sqrt() * r)).ceil() as usize;
    let mut s = Specimen::default();
    let off = n as f64 * 2.0 * 2f64.sqrt() * r / 2.0;
    for x in fcc_block(n, n, nz, r) {
        let c = [x.x - off, x.y - off, x.z];
        if (c[0] * c[0] + c[1] * c[1]).sqrt() + r <= t.specimen_radius_m && c[2] + r <= t.specimen_height_m {
            s.centers.push(c);
            s.radii.push(r);
        }
    }
    println!("{} particles", s.centers.len());
    let out = run(&t, &s, &mut ()).unwrap();
    let sm = &out.summary;
    println!("{}", serde_json::to_string_pretty(sm).unwrap());
    for r in out.records.iter().step_by(out.records.len() / 30 + 1) {
        println!("{:.5} {:.2} MPa er {:.2e} bt {} bs {} ke {:.2e}", r.axial_strain, r.stress_pa / 1e6, r.radial_strain, r.broken_tension, r.broken_shear, r.kinetic_energy_j);
    }
}
