use flicker::dispersion::*;
#[test]
fn scratch() {
    let p = Params { kappa: 20.0, tension: 0.243, k2: Some(10.0), eta1: Some(0.01), eta0: None, density: 2.43e-16, viscosity: 2.17e-4 };
    let q = 1e-3;
    println!("{:?}", p.roots(Model::ElasticSurface, q));
}
