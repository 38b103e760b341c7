//! The rapier machinery every robot shares: one multibody (reduced coordinates) in a world of
//! fixed step, its generalized coordinates read and written exactly, and user forces that last
//! one step.

use rapier2d_f64::prelude::*;

use super::Shape2d;

/// A rapier world holding one multibody, stepped at a fixed `dt` split into `substeps`.
///
/// Why a multibody: its joints are reduced coordinates, so a prismatic–revolute cart-pole has
/// exactly two degrees of freedom and the same Lagrangian as the analytic model; impulse joints
/// would instead hold the links together with constraint forces that drift and need
/// stabilization. Rapier's TGS solver runs `num_solver_iterations` substeps of `dt / substeps`,
/// each one semi-implicit (symplectic) Euler step of the multibody's dynamics.
pub(crate) struct Sim {
    pub world: PhysicsWorld,
    /// The multibody's links, root first, in insertion order (the order of the generalized
    /// coordinates).
    pub links: Vec<RigidBodyHandle>,
    /// For each generalized coordinate: (link index, spatial axis 0 = x, 1 = y, 2 = angle).
    dofs: Vec<(usize, usize)>,
}

impl Sim {
    // ANCHOR: sim_new
    /// An empty world with gravity `(0, -gravity)` and the fixed step; enhanced determinism comes
    /// from the crate feature (libm math, no SIMD, no threads).
    pub fn new(gravity: f64, dt: f64, substeps: usize) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, -gravity);
        world.integration_parameters.dt = dt;
        world.integration_parameters.num_solver_iterations = substeps;
        world
            .integration_parameters
            .num_internal_stabilization_iterations = 0;
        world.integration_parameters.max_ccd_substeps = 0;
        Sim {
            world,
            links: Vec::new(),
            dofs: Vec::new(),
        }
    }
    // ANCHOR_END: sim_new

    /// Adds the root: a fixed anchor at the origin (no collider, so the broad phase is empty).
    pub fn fixed_root(&mut self) -> RigidBodyHandle {
        let h = self.world.insert_body(RigidBodyBuilder::fixed());
        self.links.push(h);
        h
    }

    /// Adds a dynamic link with explicit mass properties (COM at the body origin) and no collider.
    pub fn link(&mut self, pose: Pose, mass: f64, inertia: f64) -> RigidBodyHandle {
        let body = RigidBodyBuilder::dynamic()
            .pose(pose)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(Vector::ZERO, mass, inertia));
        let h = self.world.insert_body(body);
        self.links.push(h);
        h
    }

    /// Joins `child` to `parent` with a multibody joint and clears rapier's default joint damping
    /// (0.1 on angular coordinates), so that an unactuated robot conserves energy; robots that
    /// want damping set it with [`Sim::set_damping`].
    pub fn joint(
        &mut self,
        parent: RigidBodyHandle,
        child: RigidBodyHandle,
        joint: impl Into<GenericJoint>,
    ) {
        self.world
            .insert_multibody_joint(parent, child, joint)
            .expect("a robot's joints form a tree");
        // A new multibody's root is free until rapier notices that its body is fixed (at the
        // next forward kinematics): do that now so the coordinates are the joints' only.
        let bodies = &self.world.bodies;
        let link = *self
            .world
            .multibody_joints
            .rigid_body_link(child)
            .expect("just jointed");
        self.world
            .multibody_joints
            .get_multibody_mut(link.multibody)
            .expect("multibody")
            .forward_kinematics(bodies, true);
        self.index_dofs();
        self.multibody_mut().damping_mut().fill(0.0);
    }

    fn index_dofs(&mut self) {
        let mb = self.multibody();
        let mut dofs = vec![(0, 0); mb.ndofs()];
        for (li, h) in self.links.iter().enumerate() {
            let Some(link_id) = self.world.multibody_joints.rigid_body_link(*h) else {
                continue;
            };
            let link = mb.link(link_id.id).expect("link of this multibody");
            let locked = link.joint().data.locked_axes.bits();
            let mut k = link.assembly_id();
            for axis in 0..3 {
                if locked & (1 << axis) == 0 && k < dofs.len() {
                    dofs[k] = (li, axis);
                    k += 1;
                }
            }
        }
        self.dofs = dofs;
    }

    fn multibody_index(&self) -> MultibodyIndex {
        self.world
            .multibody_joints
            .rigid_body_link(self.links[1])
            .expect("the first link is jointed")
            .multibody
    }

    fn multibody(&self) -> &Multibody {
        let index = self.multibody_index();
        self.world
            .multibody_joints
            .get_multibody(index)
            .expect("multibody exists")
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        let index = self.multibody_index();
        self.world
            .multibody_joints
            .get_multibody_mut(index)
            .expect("multibody exists")
    }

    /// Attaches a collision shape to link `i`: massless (the link's mass is explicit) and in
    /// the robot's collision group, so links touch the ground but never each other.
    pub fn collider(&mut self, i: usize, shape: ColliderBuilder) {
        let collider = shape.density(0.0).collision_groups(Self::ROBOT_GROUPS);
        self.world.insert_collider(collider, Some(self.links[i]));
    }

    /// A fixed ground half-plane below `y = 0` (a thick box, not part of the multibody) with
    /// Coulomb friction `friction`; only the robot's links collide with it.
    pub fn ground(&mut self, friction: f64) {
        let ground = ColliderBuilder::cuboid(1.0e3, 1.0)
            .translation(Vector::new(0.0, -1.0))
            .friction(friction)
            .collision_groups(InteractionGroups::new(
                Group::GROUP_2,
                Group::GROUP_1,
                InteractionTestMode::And,
            ));
        self.world.insert_collider(ground, None);
    }

    const ROBOT_GROUPS: InteractionGroups =
        InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And);

    /// Number of generalized coordinates.
    pub fn ndofs(&self) -> usize {
        self.dofs.len()
    }

    /// Viscous damping per generalized coordinate (N·s/m or N·m·s/rad).
    pub fn set_damping(&mut self, damping: &[f64]) {
        self.multibody_mut().damping_mut().copy_from_slice(damping);
    }

    /// Reflected rotor inertia per generalized coordinate (MuJoCo's `armature`, kg·m²).
    pub fn set_armature(&mut self, armature: &[f64]) {
        self.multibody_mut()
            .armature_mut()
            .copy_from_slice(armature);
    }

    /// Generalized coordinates `q` (joint positions, rad or m) into `q`.
    pub fn q(&self, q: &mut [f64]) {
        let mb = self.multibody();
        for (k, &(li, axis)) in self.dofs.iter().enumerate() {
            let id = self.world.multibody_joints.rigid_body_link(self.links[li]);
            let link = mb.link(id.expect("jointed").id).expect("link");
            q[k] = link.joint().coords()[axis];
        }
    }

    /// Generalized velocities `q̇` into `v`.
    pub fn v(&self, v: &mut [f64]) {
        v.copy_from_slice(self.multibody().generalized_velocity().as_slice());
    }

    /// Sets `q` and `q̇` exactly: the coordinates are first displaced by `−q_old` (which gives
    /// exactly 0 in IEEE arithmetic) and then by `q`, so the new state does not depend on the old
    /// one to the last bit. Link poses follow by forward kinematics; rapier derives the bodies'
    /// velocities from `q̇` at the start of the next step.
    pub fn set_qv(&mut self, q: &[f64], v: &[f64]) {
        let mut old = vec![0.0; self.ndofs()];
        self.q(&mut old);
        let neg: Vec<f64> = old.iter().map(|x| -x).collect();
        let mb = self.multibody_mut();
        mb.apply_displacements(&neg);
        mb.apply_displacements(q);
        mb.generalized_velocity_mut().copy_from_slice(v);
        let index = self.multibody_index();
        let bodies = &mut self.world.bodies;
        let mb = self
            .world
            .multibody_joints
            .get_multibody_mut(index)
            .expect("multibody");
        mb.forward_kinematics(bodies, true);
        mb.update_rigid_bodies(bodies, true);
    }

    /// The state `[q, q̇]` as one array of `N = 2 · ndofs` entries.
    pub fn state<const N: usize>(&self) -> [f64; N] {
        let mut s = [0.0; N];
        let (q, v) = s.split_at_mut(N / 2);
        self.q(q);
        self.v(v);
        s
    }

    /// Sets the state `[q, q̇]` from the first `2 · ndofs` entries of `s`, exactly (see
    /// [`Sim::set_qv`]).
    pub fn set_state(&mut self, s: &[f64]) {
        let n = self.ndofs();
        self.set_qv(&s[..n], &s[n..2 * n]);
    }

    /// Adds a force (world frame, at the centre of mass) to link `i` for the next step only.
    pub fn force(&mut self, i: usize, f: Vector) {
        self.world.bodies[self.links[i]].add_force(f, true);
    }

    /// Adds a torque to link `i` for the next step only.
    pub fn torque(&mut self, i: usize, t: f64) {
        self.world.bodies[self.links[i]].add_torque(t, true);
    }

    /// A joint torque `t` between link `i` and its parent `i − 1`: `+t` on the child and `−t` on
    /// the parent (the parent may be the fixed root, where the reaction does nothing).
    pub fn joint_torque(&mut self, i: usize, t: f64) {
        self.torque(i, t);
        self.torque(i - 1, -t);
    }

    // ANCHOR: sim_step
    /// One step of `dt`; then clears every user force and torque, because rapier keeps them
    /// until reset and an action must act for exactly one step.
    pub fn step(&mut self) {
        self.world.step();
        for h in &self.links {
            let rb = &mut self.world.bodies[*h];
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
    }
    // ANCHOR_END: sim_step

    /// The pose of link `i`.
    pub fn pose(&self, i: usize) -> Pose {
        *self.world.bodies[self.links[i]].position()
    }

    /// A point given in link `i`'s frame, in world coordinates.
    pub fn point(&self, i: usize, local: [f64; 2]) -> [f64; 2] {
        let p = self
            .pose(i)
            .transform_point(Vector::new(local[0], local[1]));
        [p.x, p.y]
    }

    /// Link `i` drawn as a bar between two points of its frame.
    pub fn bar(&self, i: usize, a: [f64; 2], b: [f64; 2], width: f64, color: [u8; 3]) -> Shape2d {
        Shape2d::Segment {
            a: self.point(i, a),
            b: self.point(i, b),
            width,
            color,
        }
    }
}
