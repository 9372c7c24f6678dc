use suction_grasp::scene::{MeshModel, RaycastBackend, Scene};
use suction_grasp::math::{Pose, Radius, Vec2};
use suction_grasp::raycast::HeightField;
fn main() {
    let m = MeshModel::new(suction_mesh::procedural::sphere(0.05, 256, 256).into_mesh("s")).unwrap();
    for b in [RaycastBackend::Grid, RaycastBackend::Parry] {
        let g = Scene::new(&m, Pose::IDENTITY, b);
        let e = suction_grasp::evaluate(&g, Vec2::ZERO, Radius::from_mm(20.0), &Default::default()).unwrap();
        for r in &e.rotations { println!("{b:?} {:.4} {:.5} {:?}", r.phi, r.quality, r.failure); }
        println!("{:?}", g.probe(0.0,0.0));
    }
}
