<!--
Minitaur quadruped (Ghost Robotics) for MJX, built from the PyBullet URDF's masses and link
lengths (see MINITAUR.md in the project's reference notes). Frame: x forward, y left, z up.

Legs: each leg is a planar five-bar linkage in its x-z plane. Two coaxial motors at the hip drive
the upper links (0.112 m); the short lower link (0.199 m) hangs from the front knee (a), the long
lower link (0.2315 m) from the back knee (b); they meet at the ankle, which lies 0.199 m along the
long link, and the toe is the long link's tip. The tree is cut at the ankle and closed with
<connect>: every hinge of a leg is parallel to y, so the connect's out-of-plane row is redundant
but consistent, and its two in-plane rows remove exactly the two loop DoFs (22 DoF in all:
free base + 16 hinges - 4 x 2 loop rows = 14 independent DoF).

Motor angles (qpos of motor_a_*, motor_b_*): each is the angle of its upper link from the
downward vertical, measured away from the leg axis (a: towards +x, b: towards -x), so that equal
angles mean a symmetric leg. Hence half their sum opens/closes the pair (extension) and half
their difference turns the leg (swing, positive = toe forward); mjx_mbrl/legs.py has the maps.

Masses (6.0 kg): chassis 3.0 + side pieces 2 x 0.1 + 8 motors x 0.25 + 16 links x 0.05. The motor
mass sits on the rotating upper-link body (as in the URDF), where its cylinder gives the rotor
inertia about the joint axis. All inertias are computed by MuJoCo from the geoms' shapes and
masses (inertiafromgeom), none are placeholders.

Simulation settings, chosen for MJX speed with stable contacts:
- timestep 2 ms = 3 substeps per 6 ms control step; the PD loop (kp 8, kv 0.3 on ~5e-4 kg m^2
  links) stays well inside explicit-Euler stability at this step;
- Newton solver, 4 iterations, 8 line-search iterations: MJX cost grows with iterations and
  Newton converges in few; pyramidal cones are cheaper in MJX than elliptic;
- eulerdamp disabled: no joint damping is modelled (the D term is actuator kv), so the implicit
  damping solve would only cost time;
- contacts: only the 4 toe-floor pairs below, declared explicitly; every geom has
  contype = conaffinity = 0, so MJX never builds a broad phase over the other geoms.
-->
<mujoco model="minitaur">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>
  <option timestep="0.002" iterations="4" ls_iterations="8" solver="Newton" cone="pyramidal"
          integrator="Euler">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <geom contype="0" conaffinity="0" density="0"/>
    <!-- stiff loop closure: time constant 2 timesteps, impedance near 1; keeps the ankle
         residual well under 1 mm while the leg carries the body -->
    <equality solref="0.004 1" solimp="0.99 0.999 0.001"/>
    <!-- toe-floor contacts stiffer than MuJoCo's default (0.02 s), which lets a standing toe sink
         ~2.5 mm; 0.005 s keeps it ~0.3 mm, still above 2 timesteps for stability -->
    <pair solref="0.005 1"/>
    <default class="link">
      <geom type="capsule" size="0.006" mass="0.05" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="rotor">
      <!-- motor can 0.0434 m radius, 0.026 m long, axis along y -->
      <geom type="cylinder" size="0.0434 0.013" zaxis="0 1 0" mass="0.25" rgba="0.85 0.85 0.85 1"/>
    </default>
    <default class="toe">
      <geom type="sphere" size="0.01" mass="0" rgba="0.1 0.1 0.1 1" friction="1.0 0.005 0.0001"/>
    </default>
    <default class="motor">
      <!-- pi/2 at the nominal pose in which the bodies are drawn (upper links horizontal);
           the range keeps the links from folding through the leg axis -->
      <joint type="hinge" ref="1.5707963267948966" range="0.05 3.09"/>
    </default>
    <default class="knee">
      <joint type="hinge"/>
    </default>
    <default class="pd">
      <!-- desired motor angle tracked by PD (kp N m/rad, kv N m s/rad, PyBullet's PD gains);
           torque saturates at the motor's 3.5 N m -->
      <position kp="8" kv="0.3" forcerange="-3.5 3.5" ctrlrange="0.05 3.09"/>
    </default>
  </default>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.6 0.7 0.85" rgb2="0.1 0.15 0.25" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.35 0.4 0.45" rgb2="0.25 0.3 0.35"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" friction="1.0 0.005 0.0001"/>
    <body name="base" pos="0 0 0.2">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="0.4 -1.2 0.4" xyaxes="0.95 0.31 0 -0.1 0.3 0.95"/>
      <geom name="chassis" type="box" size="0.165 0.07 0.035" mass="3.0" rgba="0.75 0.45 0.15 1"/>
      <geom name="side_left" type="box" size="0.165 0.005 0.035" pos="0 0.10 0" euler="0.0872665 0 0"
            mass="0.1" rgba="0.3 0.3 0.3 1"/>
      <geom name="side_right" type="box" size="0.165 0.005 0.035" pos="0 -0.10 0" euler="-0.0872665 0 0"
            mass="0.1" rgba="0.3 0.3 0.3 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

    <!-- leg fl: hip at (0.21, 0.15, 0). Frames below are drawn at the nominal pose
         (both upper links horizontal, swing 0), which closes the loop; joint ref makes that
         pose read as motor angles pi/2. -->
    <body name="upper_a_fl" pos="0.21 0.15 0">
      <joint name="motor_a_fl" class="motor" axis="0 -1 0"/>
      <geom class="rotor" pos="0 -0.013 0"/>
      <geom class="link" fromto="0 0 0 0.112 0 0"/>
      <body name="lower_a_fl" pos="0.112 0 0">
        <joint name="knee_a_fl" class="knee" axis="0 -1 0"/>
        <geom class="link" fromto="0 0 0 -0.112 0 -0.16449"/>
      </body>
    </body>
    <body name="upper_b_fl" pos="0.21 0.15 0">
      <joint name="motor_b_fl" class="motor" axis="0 1 0"/>
      <geom class="rotor" pos="0 0.013 0"/>
      <geom class="link" fromto="0 0 0 -0.112 0 0"/>
      <body name="lower_b_fl" pos="-0.112 0 0">
        <joint name="knee_b_fl" class="knee" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0.130291 0 -0.191354"/>
        <geom name="toe_fl" class="toe" pos="0.130291 0 -0.191354"/>
        <site name="toe_fl" pos="0.130291 0 -0.191354" size="0.005"/>
        <site name="ankle_fl" pos="0.112 0 -0.16449" size="0.004"/>
      </body>
    </body>
    <!-- leg bl: hip at (-0.21, 0.15, 0). Frames below are drawn at the nominal pose
         (both upper links horizontal, swing 0), which closes the loop; joint ref makes that
         pose read as motor angles pi/2. -->
    <body name="upper_a_bl" pos="-0.21 0.15 0">
      <joint name="motor_a_bl" class="motor" axis="0 -1 0"/>
      <geom class="rotor" pos="0 -0.013 0"/>
      <geom class="link" fromto="0 0 0 0.112 0 0"/>
      <body name="lower_a_bl" pos="0.112 0 0">
        <joint name="knee_a_bl" class="knee" axis="0 -1 0"/>
        <geom class="link" fromto="0 0 0 -0.112 0 -0.16449"/>
      </body>
    </body>
    <body name="upper_b_bl" pos="-0.21 0.15 0">
      <joint name="motor_b_bl" class="motor" axis="0 1 0"/>
      <geom class="rotor" pos="0 0.013 0"/>
      <geom class="link" fromto="0 0 0 -0.112 0 0"/>
      <body name="lower_b_bl" pos="-0.112 0 0">
        <joint name="knee_b_bl" class="knee" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0.130291 0 -0.191354"/>
        <geom name="toe_bl" class="toe" pos="0.130291 0 -0.191354"/>
        <site name="toe_bl" pos="0.130291 0 -0.191354" size="0.005"/>
        <site name="ankle_bl" pos="0.112 0 -0.16449" size="0.004"/>
      </body>
    </body>
    <!-- leg fr: hip at (0.21, -0.15, 0). Frames below are drawn at the nominal pose
         (both upper links horizontal, swing 0), which closes the loop; joint ref makes that
         pose read as motor angles pi/2. -->
    <body name="upper_a_fr" pos="0.21 -0.15 0">
      <joint name="motor_a_fr" class="motor" axis="0 -1 0"/>
      <geom class="rotor" pos="0 0.013 0"/>
      <geom class="link" fromto="0 0 0 0.112 0 0"/>
      <body name="lower_a_fr" pos="0.112 0 0">
        <joint name="knee_a_fr" class="knee" axis="0 -1 0"/>
        <geom class="link" fromto="0 0 0 -0.112 0 -0.16449"/>
      </body>
    </body>
    <body name="upper_b_fr" pos="0.21 -0.15 0">
      <joint name="motor_b_fr" class="motor" axis="0 1 0"/>
      <geom class="rotor" pos="0 -0.013 0"/>
      <geom class="link" fromto="0 0 0 -0.112 0 0"/>
      <body name="lower_b_fr" pos="-0.112 0 0">
        <joint name="knee_b_fr" class="knee" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0.130291 0 -0.191354"/>
        <geom name="toe_fr" class="toe" pos="0.130291 0 -0.191354"/>
        <site name="toe_fr" pos="0.130291 0 -0.191354" size="0.005"/>
        <site name="ankle_fr" pos="0.112 0 -0.16449" size="0.004"/>
      </body>
    </body>
    <!-- leg br: hip at (-0.21, -0.15, 0). Frames below are drawn at the nominal pose
         (both upper links horizontal, swing 0), which closes the loop; joint ref makes that
         pose read as motor angles pi/2. -->
    <body name="upper_a_br" pos="-0.21 -0.15 0">
      <joint name="motor_a_br" class="motor" axis="0 -1 0"/>
      <geom class="rotor" pos="0 0.013 0"/>
      <geom class="link" fromto="0 0 0 0.112 0 0"/>
      <body name="lower_a_br" pos="0.112 0 0">
        <joint name="knee_a_br" class="knee" axis="0 -1 0"/>
        <geom class="link" fromto="0 0 0 -0.112 0 -0.16449"/>
      </body>
    </body>
    <body name="upper_b_br" pos="-0.21 -0.15 0">
      <joint name="motor_b_br" class="motor" axis="0 1 0"/>
      <geom class="rotor" pos="0 -0.013 0"/>
      <geom class="link" fromto="0 0 0 -0.112 0 0"/>
      <body name="lower_b_br" pos="-0.112 0 0">
        <joint name="knee_b_br" class="knee" axis="0 1 0"/>
        <geom class="link" fromto="0 0 0 0.130291 0 -0.191354"/>
        <geom name="toe_br" class="toe" pos="0.130291 0 -0.191354"/>
        <site name="toe_br" pos="0.130291 0 -0.191354" size="0.005"/>
        <site name="ankle_br" pos="0.112 0 -0.16449" size="0.004"/>
      </body>
    </body>
    </body>
  </worldbody>

  <equality>
    <connect name="loop_fl" body1="lower_a_fl" body2="lower_b_fl" anchor="-0.112 0 -0.16449"/>
    <connect name="loop_bl" body1="lower_a_bl" body2="lower_b_bl" anchor="-0.112 0 -0.16449"/>
    <connect name="loop_fr" body1="lower_a_fr" body2="lower_b_fr" anchor="-0.112 0 -0.16449"/>
    <connect name="loop_br" body1="lower_a_br" body2="lower_b_br" anchor="-0.112 0 -0.16449"/>
  </equality>

  <contact>
    <pair geom1="toe_fl" geom2="floor"/>
    <pair geom1="toe_bl" geom2="floor"/>
    <pair geom1="toe_fr" geom2="floor"/>
    <pair geom1="toe_br" geom2="floor"/>
  </contact>

  <actuator>
    <position name="a_fl" joint="motor_a_fl" class="pd"/>
    <position name="b_fl" joint="motor_b_fl" class="pd"/>
    <position name="a_bl" joint="motor_a_bl" class="pd"/>
    <position name="b_bl" joint="motor_b_bl" class="pd"/>
    <position name="a_fr" joint="motor_a_fr" class="pd"/>
    <position name="b_fr" joint="motor_b_fr" class="pd"/>
    <position name="a_br" joint="motor_a_br" class="pd"/>
    <position name="b_br" joint="motor_b_br" class="pd"/>
  </actuator>
</mujoco>
