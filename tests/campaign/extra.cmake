# Campaign tests beyond the gtest programs (included inside comand_add_tests(campaign)).
#
# campaign_slurm: the tiny campaign (3 runs of 1.2 s) through a real single-node Slurm started by
# scripts/slurm-test-cluster.sh (munged, slurmctld, slurmd in a private network namespace) as a
# 2-task job array, collected and compared with the local pool. Skips (77) with the reason only
# where the cluster cannot start (programs missing, no network namespace, daemons not coming up).
if(TARGET coman-campaign)
  add_test(NAME campaign_slurm
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/campaign/slurm_campaign_test.sh $<TARGET_FILE:coman-campaign>
                   ${PROJECT_SOURCE_DIR}/tests/data/campaign/tiny_grid.yaml ${CMAKE_BINARY_DIR}/campaign-slurm)
  set_tests_properties(campaign_slurm PROPERTIES LABELS campaign SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)
endif()
