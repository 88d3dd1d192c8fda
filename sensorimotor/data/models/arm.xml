<!-- The chapter's 3-joint arm (Szepesvári & Lőrincz, 002 §3.2, its Fig. 6), nominal constants.

     Joints (MuJoCo's are relative): base rotation φ₁ = θ₁ about z; shoulder elevation φ₂ = θ₂
     from the horizontal; elbow φ₃ = θ₃ − θ₂, the forearm's angle to the upper arm (the chapter's
     θ₃ is the forearm's absolute elevation). At zero the arm lies stretched along x.

     Masses: a point mass M₁ = 10 kg at the elbow, M₂ = 10 kg at the end; the base has inertia
     J = 0.5 kg m² about z; the links are massless (L₁ = 0.6 m, L₂ = 0.8 m).

     Actuators: the chapter's torques u act on its absolute angles, so u₃ drives the forearm's
     elevation θ₃ = φ₂ + φ₃ through a fixed tendon (as a parallelogram drive from the shoulder would);
     u₁, u₂ drive the base and the shoulder.

     Friction: the chapter's viscous friction k θ̇ on every absolute angle (k = 20 kg m²/s), as
     joint damping on φ₁ and φ₂ and tendon damping on θ₃ = φ₂ + φ₃: the same dissipation
     ½ k (θ̇₁² + θ̇₂² + θ̇₃²). -->
<mujoco model="pda-arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" integrator="RK4" gravity="0 0 -9.81"/>
  <default>
    <geom type="capsule" size="0.05" contype="0" conaffinity="0" mass="0" rgba="0.3 0.5 0.8 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" pos="0 0 -1.5" rgba="0.9 0.9 0.9 1"/>
    <body name="base">
      <joint name="base" type="hinge" axis="0 0 1" range="-3.141592653589793 3.141592653589793" limited="false" damping="20"/>
      <inertial pos="0 0 0" mass="1e-6" diaginertia="0.25 0.25 0.5"/>
      <geom name="base" type="cylinder" fromto="0 0 -0.1 0 0 0" size="0.08"/>
      <body name="upper_arm">
        <joint name="shoulder" type="hinge" axis="0 -1 0" range="-3.141592653589793 3.141592653589793" limited="false" damping="20"/>
        <inertial pos="0.6 0 0" mass="10" diaginertia="1e-12 1e-12 1e-12"/>
        <geom name="upper_arm" fromto="0 0 0 0.6 0 0"/>
        <body name="forearm" pos="0.6 0 0">
          <joint name="elbow" type="hinge" axis="0 -1 0" range="-3.141592653589793 3.141592653589793" limited="false"/>
          <inertial pos="0.8 0 0" mass="10" diaginertia="1e-12 1e-12 1e-12"/>
          <geom name="forearm" fromto="0 0 0 0.8 0 0"/>
          <site name="end" pos="0.8 0 0" size="0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="forearm_elevation" damping="20">
      <joint joint="shoulder" coef="1"/>
      <joint joint="elbow" coef="1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="base" joint="base"/>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="forearm_elevation" tendon="forearm_elevation"/>
  </actuator>
</mujoco>
