//! The paper's scenario (placeholder until the simulator lands): evaluates the controller at
//! the initial states of the paper's two followers.
use nalgebra::{Vector2, Vector4};
use tvset_core::control::FormationController;
use tvset_core::path::{Path, Sinusoid};

fn main() -> Result<(), tvset_core::Error> {
    let ctrl = FormationController::new(0.2, 0.2)?;
    let leader = Sinusoid::paper().sample(0.0);
    for (eta, off) in [
        (Vector4::new(-20.0, -2.0, -1.0, -2.0), Vector2::new(-5.0, 7.0)),
        (Vector4::new(-1.0, -10.0, 3.0, -2.0), Vector2::new(-12.0, 0.0)),
    ] {
        let p = leader.pos + off;
        let target = Vector4::new(p.x, p.y, leader.vel.x, leader.vel.y);
        let rate = Vector4::new(leader.vel.x, leader.vel.y, leader.acc.x, leader.acc.y);
        let u = ctrl.control(&eta, &target, &rate, &leader.acc);
        println!("u(0) = [{:.6}, {:.6}]", u.x, u.y);
    }
    Ok(())
}
