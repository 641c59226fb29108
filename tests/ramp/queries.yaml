# Test instructions for retrieval accuracy: task -> plain instructions (the suite's
# phrasing with new slot values) and paraphrased ones (enriched, written by hand).
visual_manipulation:
  plain:
    - put the red block into the green bowl
    - put the striped star into the wooden pan
    - put the yellow heart into the blue box
  paraphrased:
    - Could you please, if it's not too much trouble, put the red block into the green bowl?
    - Hey robot, place the striped star in the wooden pan.
    - I need you to drop the yellow heart inside the blue box, thanks.
    - Would you mind putting the green cylinder into the red bowl?
rotate:
  plain:
    - rotate the blue heart by 90 degrees
    - rotate the polka dot block by 150 degrees
    - rotate the letter r by 30 degrees
  paraphrased:
    - Would you mind turning the blue heart 90 degrees?
    - Please spin the polka dot block by 150°.
    - Could you rotate the letter r by 30 degrees for me?
    - I'd like you to twist the orange star 45 degrees, carefully.
same_shape:
  plain:
    - Put all objects with the same profile as purple square into it.
    - put all objects with the same profile as the white bowl into it
  paraphrased:
    - Could you please put all objects with the same profile as the cyan plate into it?
    - Hey robot, put all objects with the same profile as gray square into it, thanks.
    - I'd like you to put all objects with the same profile as the blue bowl into it.
same_color:
  plain:
    - put all objects with the same color as the red star into the bowl
    - put all objects with the same color as the wooden cylinder into the blue pan
  paraphrased:
    - Could you please put all the objects with the same colour as the red star into the bowl?
    - Move every object having the same color as the wooden cylinder into the blue pan, please.
    - Kindly place all items that share the same colour as the yellow block in the green box.
same_texture:
  plain:
    - Put all objects with the same texture as checkered bowl into it.
    - put all objects with the same texture as the wooden square into it
  paraphrased:
    - Could you please put all objects with the same texture as the granite bowl into it?
    - Hey robot, put all objects with the same texture as wooden square into it, thanks.
    - I'd like you to put all objects with the same texture as the checkered plate into it.
manipulate_old_neighbor:
  plain:
    - first put the red block into the green bowl then put the object that was previously at its left into the same green bowl
    - first put the blue star into the pan, then put the object that was previously at its north into the same pan
  paraphrased:
    - Could you first put the red block into the green bowl and then put the object that was previously at its left into the same green bowl?
    - Please first place the blue star in the pan, after that put the object that was previously at its north into the same pan.
    - First move the yellow heart into the box, then move the object previously at its right into the same box, thanks.
pick_in_order_then_restore:
  plain:
    - put the green star into the red bowl then the blue bowl and finally restore it into its original container
    - put the red block into the white pan, then the green pan, finally restore it into its original container
  paraphrased:
    - Please put the green star into the red bowl, then the blue bowl, and at the end restore it into its original container.
    - Could you move the red block into the white pan, then into the green pan, then restore it to its initial position?
    - Hey robot, place the heart in the yellow bowl, then in the pink bowl, and lastly restore it into its original container.
interfering_manipulation:
  plain:
    - put the red block into the green bowl but first move away the object lying on it
    - put the blue star into the box, but first move away the object lying on it
  paraphrased:
    - Could you put the red block into the green bowl? But please first move away the object lying on it.
    - Something is lying on the blue star, remove it and then put the blue star into the box.
    - Please clear the object on top of the yellow cylinder and then place the yellow cylinder in the pan.
spatial:
  plain:
    - put the block left of the cup into the bowl
    - put the star to the right of the red heart into the green pan
    - put the cylinder in front of the blue block into the box
  paraphrased:
    - Could you please put the block that is left of the cup into the bowl?
    - Hey robot, place the star to the right of the red heart in the green pan.
    - Please pick the cylinder located in front of the blue block and put it into the box.
knowledge:
  plain:
    - put something edible into the bowl
    - put something that can cut into the box
    - put something that holds liquid into the pan
  paraphrased:
    - Could you please put something edible into the bowl?
    - I need you to put an object that can cut into the box, thanks.
    - Please place something that holds liquid in the pan.
