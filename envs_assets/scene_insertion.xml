<!--
  Experiment III: bimanual peg-in-hole. The reference arm (left) holds a block with a blind square
  hole, the tool arm (right) holds a round peg that extends its stylus; a task inserts the peg by
  force control along the insertion axis, S2's y axis (left_ee's y column), pressing along -y_R.
  No table.

  Held objects are free bodies, each held by a weld (off until a task's reset puts the body at
  tool pose * relpose and switches it on):
    hold_block: left_tool -> block (relpose 0 0.05 0.13, identity): the block's frame has
                left_tool's orientation, its origin is the mouth's centre, 50 mm from left_ee
                along left_ee's +y; the block's back face (y = -35 mm) rests on the stylus tip
                sphere (radius 15 mm).
    hold_peg:   right_tool -> peg (relpose 0 0 0.16, identity): the peg's axis is right_tool's z
                axis (the stylus's), from z = 0.13 (right_ee, the tip sphere's centre) to
                z = 0.19: its end face (site peg_tip) is 60 mm beyond right_ee.
  Geometry (block frame: y = hole axis, out of the hole; origin = site hole_mouth):
    peg: geom "peg", a cylinder of radius 10 mm, length 60 mm, mass 0.05 kg; site "peg_tip" at
         the centre of its end face, peg frame z = the peg's axis toward peg_tip.
    block: mass 0.2 kg; a square opening of side 21 mm (0.5 mm clearance each side) in walls 10 mm
         thick whose y = 0 faces make the top face around the mouth, a blind hole 25 mm deep closed
         by "hole_bottom" (10 mm thick); sites "hole_mouth" (y = 0, the mouth plane's centre) and
         "hole_bottom" (the bottom face's centre, y = -25 mm). The mouth's four inner edges carry a
         45° chamfer of 1.5 mm (along the top face and down the wall): at height y in [-1.5, 0] mm
         the opening is the square of half-width 12 mm + y, the chamfer planes of neighbouring
         walls meeting on the corners' diagonals. MuJoCo has no boolean geometry, so each wall N
         (1: +x, 2: -x, 3: +z, 4: -z; 1, 2 span the block's full z, 3, 4 lie between them) is three
         boxes: "hole_wall_N_low" (y from -25 to -1.5 mm, inner face at 10.5 mm),
         "hole_wall_N_top" (y from -1.5 to 0, from 12 mm outward; 3, 4 span x from -12 to 12 mm)
         and "hole_chamfer_N", a box of square section (side 1.5 mm * sqrt 2) turned 45° about
         the edge, one face the chamfer plane from (12 mm, y = 0) to (10.5 mm, y = -1.5 mm), the
         other two corners of its section at (13.5, -1.5) and (12, -3) mm inside the wall, 24 mm
         long (to 12 mm either side, which fills the corners up to the diagonals). No box reaches
         above y = 0 or into the opening above the chamfer planes (tests/test_insertion_scene.py).
         All 13 of the block's colliding geoms, in the model's order, as a task's surfaces:
         ("hole_wall_1_low", "hole_wall_1_top", "hole_chamfer_1", "hole_wall_2_low", "hole_wall_2_top", "hole_chamfer_2", "hole_wall_3_low", "hole_wall_3_top", "hole_chamfer_3", "hole_wall_4_low", "hole_wall_4_top", "hole_chamfer_4", "hole_bottom")
  Collisions: the peg (contype 4, conaffinity 8) touches only the block's geoms (contype 8,
  conaffinity 4); the stylus tips (contype 2, conaffinity 1) touch neither. The peg-block contact
  is stiffer than the tips' (solref 0.002 1, solimp 0.95 0.99 0.001): a 100 N push on the free peg
  penetrates the bottom 0.14 mm (the tips' 0.01 1 / 0 0.9 0.005: 10 mm). The welds take the same
  solimp (MuJoCo's default 0.9 0.95 0.001 let a 30 N side load at peg_tip move it 4.0 mm, this one
  0.9 mm; 30 N along the peg's axis: 0.11 to 0.17 mm). tests/test_insertion_scene.py measures them.
  Start joint angles: envs_assets/insertion_start_poses.json (scripts/insertion_start_poses.py);
  the free bodies' pos/quat below are their placement at those angles (rounded), for viewing only.
  Lengths in metres, masses in kg.
-->
<mujoco model="dualarm_insertion">
  <include file="robot.xml"/>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>
  <default>
    <default class="peg">
      <geom contype="4" conaffinity="8" condim="3" friction="0.3 0.005 0.0001"
            solref="0.002 1" solimp="0.95 0.99 0.001" group="0" rgba="0.75 0.75 0.8 1"/>
    </default>
    <default class="block">
      <geom type="box" contype="8" conaffinity="4" condim="3" friction="0.3 0.005 0.0001"
            solref="0.002 1" solimp="0.95 0.99 0.001" group="0" rgba="0.2 0.45 0.7 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -1.5 3" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.85 0.85 0.85 1" contype="0" conaffinity="0"/>
    <body name="block" pos="0.1 0.5 1.05" quat="-0.5 -0.5 0.5 0.5">
      <freejoint name="block_free"/>
      <!-- 41 x 35 x 41 mm, its centre of mass 17.5 mm below the mouth -->
      <inertial pos="0 -0.0175 0" mass="0.2" diaginertia="4.84e-5 5.6e-5 4.84e-5"/>
      <!-- each wall: its part below the chamfer, its top 1.5 mm outside the chamfer, and the chamfer
           box (turned 45° about the edge; its face toward the opening is the chamfer plane) -->
      <geom name="hole_wall_1_low" class="block" size="0.005 0.01175 0.0205" pos="0.0155 -0.01325 0"/>
      <geom name="hole_wall_1_top" class="block" size="0.00425 0.00075 0.0205" pos="0.01625 -0.00075 0"/>
      <geom name="hole_chamfer_1" class="block" size="0.0010606601717798 0.0010606601717798 0.012"
            pos="0.012 -0.0015 0" quat="0.9238795325112867 0 0 0.3826834323650898"/>
      <geom name="hole_wall_2_low" class="block" size="0.005 0.01175 0.0205" pos="-0.0155 -0.01325 0"/>
      <geom name="hole_wall_2_top" class="block" size="0.00425 0.00075 0.0205" pos="-0.01625 -0.00075 0"/>
      <geom name="hole_chamfer_2" class="block" size="0.0010606601717798 0.0010606601717798 0.012"
            pos="-0.012 -0.0015 0" quat="0.9238795325112867 0 0 0.3826834323650898"/>
      <geom name="hole_wall_3_low" class="block" size="0.0105 0.01175 0.005" pos="0 -0.01325 0.0155"/>
      <geom name="hole_wall_3_top" class="block" size="0.012 0.00075 0.00425" pos="0 -0.00075 0.01625"/>
      <geom name="hole_chamfer_3" class="block" size="0.012 0.0010606601717798 0.0010606601717798"
            pos="0 -0.0015 0.012" quat="0.9238795325112867 0.3826834323650898 0 0"/>
      <geom name="hole_wall_4_low" class="block" size="0.0105 0.01175 0.005" pos="0 -0.01325 -0.0155"/>
      <geom name="hole_wall_4_top" class="block" size="0.012 0.00075 0.00425" pos="0 -0.00075 -0.01625"/>
      <geom name="hole_chamfer_4" class="block" size="0.012 0.0010606601717798 0.0010606601717798"
            pos="0 -0.0015 -0.012" quat="0.9238795325112867 0.3826834323650898 0 0"/>
      <geom name="hole_bottom" class="block" size="0.0205 0.005 0.0205" pos="0 -0.03 0"/>
      <site name="hole_mouth" pos="0 0 0" size="0.003" rgba="0.1 0.9 0.1 0.8"/>
      <site name="hole_bottom" pos="0 -0.025 0" size="0.003" rgba="0.9 0.9 0.1 0.8"/>
    </body>
    <body name="peg" pos="0.1 0.5 1.085" quat="0 -0.1305 0.9914 0">
      <freejoint name="peg_free"/>
      <inertial pos="0 0 0" mass="0.05" diaginertia="1.625e-5 1.625e-5 2.5e-6"/>
      <geom name="peg" class="peg" type="cylinder" size="0.01 0.03"/>
      <site name="peg_tip" pos="0 0 0.03" size="0.003" rgba="0.9 0.1 0.9 0.8"/>
    </body>
  </worldbody>
  <equality>
    <weld name="hold_block" body1="left_tool" body2="block" relpose="0 0.05 0.13 1 0 0 0"
          active="false" solref="0.002 1" solimp="0.95 0.99 0.001"/>
    <weld name="hold_peg" body1="right_tool" body2="peg" relpose="0 0 0.16 1 0 0 0"
          active="false" solref="0.002 1" solimp="0.95 0.99 0.001"/>
  </equality>
</mujoco>
